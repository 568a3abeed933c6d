"""CL point lists: JSON `{"units", "reference", "points": [[x, y, z], ...], "breaks": [i, ...]}`
(or `"passes": [[[x, y, z], ...], ...]`) and CSV with a header `x,y,z` (optional columns
`pass`, `rapid`, `feed`). Readers and writers."""

from __future__ import annotations

import io
import json
import math

import numpy as np

from service.errors import LimitError, ParseError, ParseIssue
from service.toolpath.formats.text import split_lines
from service.toolpath.model import DEFAULT_LIMITS, INCH, REFERENCES, Limits, Toolpath

UNITS = ("mm", "inch")


def _pos_of(text: str, needle: str) -> tuple[int, int]:
    i = text.find(needle)
    if i < 0:
        return 1, 1
    return text.count("\n", 0, i) + 1, i - (text.rfind("\n", 0, i) + 1) + 1


def _choose(fmt, what, in_file, requested, allowed, text, key):
    if in_file is not None and in_file not in allowed:
        line, col = _pos_of(text, f'"{key}"')
        raise ParseError(
            [ParseIssue(line, col, f"bad-{what}", f"{what} must be one of {allowed}, got {in_file!r}")], fmt
        )
    if in_file is not None and requested is not None and in_file != requested:
        line, col = _pos_of(text, f'"{key}"')
        raise ParseError(
            [ParseIssue(line, col, f"{what}-conflict", f"the file says {in_file}, the request says {requested}")], fmt
        )
    value = in_file if in_file is not None else requested
    if value is None:
        raise ParseError(
            [
                ParseIssue(
                    1,
                    1,
                    f"{what}-missing",
                    f'the {what} is not given: put "{key}" in the file or give it in the request',
                )
            ],
            fmt,
        )
    return value


def _int(digits: str) -> int | float:
    """A JSON integer; one too long for a float (a 400-digit coordinate) becomes inf, which
    the checks below refuse as not finite, with its place."""
    return int(digits) if len(digits) <= 18 else float(digits)


def read_json(text: str, units=None, reference=None, tool_radius=None, limits: Limits = DEFAULT_LIMITS) -> Toolpath:
    try:
        doc = json.loads(text, parse_int=_int)
    except json.JSONDecodeError as exc:
        raise ParseError([ParseIssue(exc.lineno, exc.colno, "json-syntax", exc.msg)], "json") from None
    except RecursionError:
        raise ParseError([ParseIssue(1, 1, "json-syntax", "nesting too deep")], "json") from None
    if not isinstance(doc, dict):
        raise ParseError([ParseIssue(1, 1, "json-structure", 'the document must be an object with "points"')], "json")
    unknown = set(doc) - {"units", "reference", "points", "passes", "breaks", "tool_radius", "comment"}
    if unknown:
        key = sorted(unknown)[0]
        line, col = _pos_of(text, f'"{key}"')
        raise ParseError([ParseIssue(line, col, "json-unknown-key", f"unknown key {key!r}")], "json")
    u = _choose("json", "units", doc.get("units"), units, UNITS, text, "units")
    ref = _choose("json", "reference", doc.get("reference"), reference, REFERENCES, text, "reference")
    if ("points" in doc) == ("passes" in doc):
        raise ParseError([ParseIssue(1, 1, "json-structure", 'give either "points" or "passes"')], "json")
    key = "points" if "points" in doc else "passes"
    passes = [doc["points"]] if key == "points" else doc["passes"]
    if not isinstance(passes, list) or not all(isinstance(p, list) for p in passes):
        line, col = _pos_of(text, f'"{key}"')
        raise ParseError([ParseIssue(line, col, "json-structure", f'"{key}" must be a list')], "json")
    flat, brk = [], []
    for k, pas in enumerate(passes):
        for i, p in enumerate(pas):
            where = f"{key}[{i}]" if key == "points" else f"passes[{k}][{i}]"
            if not (
                isinstance(p, list)
                and len(p) == 3
                and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in p)
            ):
                line, col = _pos_of(text, f'"{key}"')
                raise ParseError(
                    [
                        ParseIssue(
                            line, col, "json-point", f"{where} must be [x, y, z] numbers, got {json.dumps(p)[:60]}"
                        )
                    ],
                    "json",
                )
            if not all(math.isfinite(c) for c in p):
                line, col = _pos_of(text, f'"{key}"')
                raise ParseError([ParseIssue(line, col, "json-point", f"{where} is not finite")], "json")
            flat.append(p)
            brk.append(i == 0)
        if len(flat) > limits.max_points:
            raise LimitError("max_points", f"the toolpath has more than {limits.max_points} points")
    if not flat:
        raise ParseError([ParseIssue(1, 1, "no-motion", "no points")], "json")
    breaks = np.array(brk)
    if "breaks" in doc:
        b = doc["breaks"]
        if (
            key == "passes"
            or not isinstance(b, list)
            or not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(flat) for i in b)
        ):
            line, col = _pos_of(text, '"breaks"')
            raise ParseError(
                [
                    ParseIssue(
                        line,
                        col,
                        "json-breaks",
                        '"breaks" must list indices of points that start a pass (with "points" only)',
                    )
                ],
                "json",
            )
        breaks[b] = True
    tr = doc.get("tool_radius")
    if tr is not None and (
        not isinstance(tr, (int, float)) or isinstance(tr, bool) or not tr > 0 or not math.isfinite(tr)
    ):
        line, col = _pos_of(text, '"tool_radius"')
        raise ParseError([ParseIssue(line, col, "json-tool-radius", "tool_radius must be a finite number > 0")], "json")
    scale = INCH if u == "inch" else 1.0
    pts = np.asarray(flat, dtype=np.float64) * scale
    _check_range(pts, limits, "json")
    n = len(pts)
    return Toolpath(
        pts,
        np.zeros(n, bool),
        np.full(n, math.nan),
        np.arange(1, n + 1),
        breaks,
        reference=ref,
        tool_radius=None if tr is None else tr * scale,
        source_format="json",
        source_units=u,
    )


def _check_range(pts, limits, fmt):
    bad = np.nonzero(np.abs(pts).max(axis=1) > limits.max_abs_coordinate)[0]
    if len(bad):
        raise ParseError(
            [
                ParseIssue(
                    int(bad[0]) + 1,
                    1,
                    "coordinate-range",
                    f"point {int(bad[0])} is outside +-{limits.max_abs_coordinate:g} mm",
                )
            ],
            fmt,
        )


def read_csv(text: str, units=None, reference=None, limits: Limits = DEFAULT_LIMITS) -> Toolpath:
    lines = split_lines(text, limits, "csv")
    if units not in UNITS:
        raise ParseError(
            [
                ParseIssue(
                    1, 1, "units-missing", "a CSV file does not say its units: give units (mm or inch) in the request"
                )
            ],
            "csv",
        )
    if reference not in REFERENCES:
        raise ParseError(
            [
                ParseIssue(
                    1,
                    1,
                    "reference-missing",
                    "a CSV file does not say its CL reference: give reference (tip or center) in the request",
                )
            ],
            "csv",
        )
    head_at = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if head_at is None:
        raise ParseError([ParseIssue(1, 1, "no-motion", "empty file")], "csv")
    header = [h.strip().lower() for h in lines[head_at].split(",")]
    allowed = {"x", "y", "z", "pass", "rapid", "feed"}
    for k, h in enumerate(header):
        if h not in allowed or header.count(h) > 1:
            col = sum(len(c) + 1 for c in lines[head_at].split(",")[:k]) + 1
            raise ParseError(
                [
                    ParseIssue(
                        head_at + 1,
                        col,
                        "csv-header",
                        f"unknown or repeated column {h!r}; expected x,y,z[,pass,rapid,feed]",
                    )
                ],
                "csv",
            )
    if header[:3] != ["x", "y", "z"]:
        raise ParseError([ParseIssue(head_at + 1, 1, "csv-header", "the header must start with x,y,z")], "csv")
    ncol = len(header)
    rows, src = [], []
    issues = []
    for i in range(head_at + 1, len(lines)):
        ln = lines[i]
        if not ln.strip():
            continue
        cells = ln.split(",")
        if len(cells) != ncol:
            issues.append(ParseIssue(i + 1, 1, "csv-columns", f"{len(cells)} values, the header has {ncol}"))
        else:
            try:
                row = [float(c) for c in cells]
            except ValueError:
                col = 1
                for c in cells:
                    try:
                        float(c)
                    except ValueError:
                        issues.append(ParseIssue(i + 1, col, "bad-number", f"{c.strip()!r} is not a number"))
                        break
                    col += len(c) + 1
            else:
                if not all(math.isfinite(v) for v in row):
                    issues.append(ParseIssue(i + 1, 1, "bad-number", "value is not finite"))
                else:
                    rows.append(row)
                    src.append(i + 1)
        if len(issues) >= limits.max_errors:
            break
        if len(rows) > limits.max_points:
            raise LimitError("max_points", f"the toolpath has more than {limits.max_points} points")
    if issues:
        raise ParseError(issues, "csv")
    if not rows:
        raise ParseError([ParseIssue(head_at + 1, 1, "no-motion", "no points")], "csv")
    a = np.asarray(rows, dtype=np.float64)
    scale = INCH if units == "inch" else 1.0
    pts = a[:, :3] * scale
    n = len(pts)
    brk = np.zeros(n, bool)
    if "pass" in header:
        p = a[:, header.index("pass")]
        brk[1:] = p[1:] != p[:-1]
    rapid = a[:, header.index("rapid")] != 0 if "rapid" in header else np.zeros(n, bool)
    feed = a[:, header.index("feed")] * scale if "feed" in header else np.full(n, math.nan)
    _check_range(pts, limits, "csv")
    return Toolpath(
        pts, rapid, feed, np.asarray(src), brk, reference=reference, source_format="csv", source_units=units
    )


def write_json(path: Toolpath) -> str:
    pts = path.points.tolist()
    doc = {
        "units": "mm",
        "reference": path.reference,
        "points": pts,
        "breaks": [int(i) for i in np.nonzero(path.breaks)[0] if i > 0],
    }
    if path.tool_radius:
        doc["tool_radius"] = path.tool_radius
    return json.dumps(doc)


def write_csv(path: Toolpath, digits: int = 6) -> str:
    buf = io.StringIO()
    buf.write("x,y,z,pass,rapid\n")
    passes = np.cumsum(path.breaks)
    fmt = f"{{:.{digits}f}}"
    for p, k, r in zip(path.points, passes, path.rapid, strict=True):
        buf.write(f"{fmt.format(p[0])},{fmt.format(p[1])},{fmt.format(p[2])},{int(k)},{int(r)}\n")
    return buf.getvalue()
