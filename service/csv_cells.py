"""Text cells of the CSV files the service writes, made safe to open in a spreadsheet: a text
that begins with = + - @ (or a tab or carriage return) is a formula there (CSV injection: a
toolpath named =HYPERLINK(…) would run in the reader's spreadsheet), so it is written with a
leading apostrophe, which the spreadsheet shows as text. Numbers are written as they are."""

from __future__ import annotations

FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def text_cell(value: object) -> object:
    """The cell of a value: a text that a spreadsheet would take as a formula, quoted."""
    if isinstance(value, str) and value.startswith(FORMULA_STARTS):
        return "'" + value
    return value
