"""Bytes to lines, with the checks every text format shares: size, NUL bytes, UTF-8, line
length — each an issue with line and column."""

from __future__ import annotations

from service.errors import LimitError, ParseError, ParseIssue
from service.toolpath.model import Limits


def _line_col(data: bytes, offset: int) -> tuple[int, int]:
    line = data.count(b"\n", 0, offset) + 1
    start = data.rfind(b"\n", 0, offset) + 1
    return line, offset - start + 1


def decode(data: bytes | str, limits: Limits, fmt: str) -> str:
    """UTF-8 text of an upload, or a ParseError saying where it is not text."""
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogatepass")
    if len(data) > limits.max_bytes:
        raise LimitError("max_bytes", f"the file has {len(data)} bytes, more than the limit of {limits.max_bytes}")
    nul = data.find(b"\x00")
    if nul >= 0:
        line, col = _line_col(data, nul)
        raise ParseError([ParseIssue(line, col, "nul-byte", "NUL byte in the file: it is not text")], fmt)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line, col = _line_col(data, exc.start)
        raise ParseError(
            [ParseIssue(line, col, "encoding", f"not UTF-8 (byte 0x{data[exc.start]:02x})")], fmt
        ) from None
    if text.startswith("\ufeff"):
        text = text[1:]
    return text


def split_lines(text: str, limits: Limits, fmt: str) -> list[str]:
    """Lines without their ends (LF or CRLF); a line over the length limit is an issue."""
    if "\r" in text:
        text = text.replace("\r\n", "\n")
        cr = text.find("\r")
        if cr >= 0:
            line = text.count("\n", 0, cr) + 1
            col = cr - (text.rfind("\n", 0, cr) + 1) + 1
            raise ParseError([ParseIssue(line, col, "bare-cr", "carriage return without line feed")], fmt)
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    maxlen = limits.max_line_length
    if lines and max(map(len, lines)) > maxlen:
        issues = [
            ParseIssue(i + 1, maxlen + 1, "line-too-long", f"line of {len(ln)} characters, over {maxlen}")
            for i, ln in enumerate(lines)
            if len(ln) > maxlen
        ][: limits.max_errors]
        raise ParseError(issues, fmt)
    return lines
