"""Format detection and the one entry point `read_toolpath`."""

from __future__ import annotations

import re
from typing import get_args

from service.errors import ParameterError, ParseError, ParseIssue
from service.toolpath.formats import registry
from service.toolpath.formats.arcs import MIN_CHORD_TOLERANCE
from service.toolpath.formats.compensation import CompRadii
from service.toolpath.formats.dialects import DIALECTS, DialectName
from service.toolpath.formats.frames import parse_work_offsets
from service.toolpath.formats.registry import ReadOptions, Units
from service.toolpath.formats.text import decode
from service.toolpath.model import DEFAULT_LIMITS, REFERENCES, Limits, Toolpath

IJK = ("start", "end", "absolute")  # what G-code arc offsets are measured from

APT_LINE = re.compile(
    r"^\s*(GOTO|FROM|CUTTER|TLDATA|UNITS|FEDRAT|CIRCLE|PARTNO|MULTAX|LOADTL|GODLTA|RAPID\s*$|FINI\s*$|\$\$)", re.I
)
GCODE_LINE = re.compile(r"^\s*(%|(N\d+\s*)?[GM]\s*\d|(N\d+\s*)?[XYZ]\s*[+-]?[\d.])", re.I)
HEIDENHAIN_START = re.compile(r"^\s*\d*\s*BEGIN\s+PGM\s+\S+\s+(MM|INCH)\b", re.I)
CSV_HEAD = re.compile(r"^\s*x\s*,\s*y\s*,\s*z\s*(,|$)", re.I)


def detect_format(text: str) -> str:
    head = text.lstrip()
    if head.startswith("{"):
        return "json"
    lines = [ln for ln in text.split("\n", 400)[:400] if ln.strip()]
    if lines and CSV_HEAD.match(lines[0]):
        return "csv"
    if lines and HEIDENHAIN_START.match(lines[0]):
        return "heidenhain"
    apt = sum(1 for ln in lines if APT_LINE.match(ln))
    gcode = sum(1 for ln in lines if GCODE_LINE.match(ln))
    if apt and gcode:
        raise ParseError(
            [
                ParseIssue(
                    1,
                    1,
                    "format-ambiguous",
                    f"the file looks like both APT ({apt} lines) and G-code ({gcode} lines): give format",
                )
            ],
            "toolpath",
        )
    if apt:
        return "apt"
    if gcode:
        return "gcode"
    raise ParseError(
        [ParseIssue(1, 1, "format-unknown", "not G-code, Heidenhain, APT CLDATA, JSON or CSV points: give format")],
        "toolpath",
    )


def read_toolpath(
    data: bytes | str,
    format: str | None = None,
    units: str | None = None,
    reference: str | None = None,
    tool_radius: float | None = None,
    chord_tolerance: float = 0.001,
    limits: Limits = DEFAULT_LIMITS,
    dialect: str | None = None,
    radii: CompRadii | None = None,
    work_offsets: str | None = None,
    ijk: str | None = None,
) -> Toolpath:
    """Read a toolpath file (bytes as uploaded) strictly; raise ParseError with where and why.

    format : gcode, apt, json, csv, or None to detect it
    units : mm or inch, when the file does not say (a file that says must agree)
    reference : tip or center; G-code and APT default to the tool tip, CSV needs it
    tool_radius : mm, for APT files without CUTTER/TLDATA (must agree with the file's)
    dialect : the G-code dialect (formats.dialects), or None to detect it
    radii : where G-code's cutter compensation (G41/G42) takes its radius (formats.compensation)
    work_offsets : JSON, where G-code's work coordinate systems have their zero (formats.frames)
    ijk : start, end or absolute: what G-code's arc offsets are measured from (default start)
    """
    if format is not None:
        registry.get(format)
    if units is not None and units not in ("mm", "inch"):
        raise ParameterError("units", f"must be mm or inch, got {units!r}")
    if reference is not None and reference not in REFERENCES:
        raise ParameterError("reference", f"must be tip or center, got {reference!r}")
    offsets = parse_work_offsets(work_offsets)
    if ijk is not None and ijk not in IJK:
        raise ParameterError("ijk", f"must be one of {', '.join(IJK)}, got {ijk!r}")
    if dialect is not None and dialect not in DIALECTS:
        raise ParameterError("dialect", f"must be one of {', '.join(DIALECTS)}, got {dialect!r}")
    if not (MIN_CHORD_TOLERANCE <= chord_tolerance <= 1):
        raise ParameterError("chord_tolerance", f"must be in [{MIN_CHORD_TOLERANCE:g}, 1] mm, got {chord_tolerance}")
    fmt_hint = format or "toolpath"
    text = decode(data, limits, fmt_hint)
    if not text.strip():
        raise ParseError([ParseIssue(1, 1, "empty", "the file is empty")], fmt_hint)
    fmt = format or detect_format(text)
    unit: Units | None = "inch" if units == "inch" else "mm" if units == "mm" else None
    name: DialectName | None = next((d for d in get_args(DialectName) if d == dialect), None)
    return registry.get(fmt).read(
        text, ReadOptions(unit, reference, tool_radius, chord_tolerance, limits, name, radii, offsets, ijk or "start")
    )
