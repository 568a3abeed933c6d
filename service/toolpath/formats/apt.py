"""APT CLDATA source (ISO 3592 / ISO 4343) as CAM post-processors write it: reader and writer.

Records are `MAJOR/args`, continued by a trailing `$`, with `$$` comments. The CL point of
APT is the tool tip (end point of the tool) unless the caller says otherwise. A CIRCLE record
describes the arc to the GOTO that follows it: counter-clockwise about its axis vector.

NX's MSYS gives the machine frame the CL data are written in (its origin, X and Y axes in the
part's frame): the points are taken into the part's frame through it, so that a setup with its
origin anywhere on the part is checked where the part is. A frame turned about Z is applied; one
whose Z is not the part's +Z machines the part from another side (refused: 3-axis from +Z).
Drilling cycles are expanded hole by hole (`apt_cycles`).
"""

from __future__ import annotations

import math
import re

from service.errors import ParameterError, ParseError, ParseIssue
from service.toolpath.cutters import Tool, tool_from_apt, tool_from_tldata
from service.toolpath.formats.apt_cycles import AptCycle, CycleError, parse_cycle
from service.toolpath.formats.arcs import arc_chords
from service.toolpath.formats.cycles import hole_moves
from service.toolpath.formats.splines import clamped_knots, spline_chords
from service.toolpath.formats.text import split_lines
from service.toolpath.model import DEFAULT_LIMITS, INCH, Limits, PathBuilder, Toolpath, tool_indices

IGNORED = frozenset(
    {
        "PAINT",
        "PPRINT",
        "TOOL PATH",
        "END-OF-PATH",
        "FINI",
        "PARTNO",
        "MACHIN",
        "SPINDL",
        "COOLNT",
        "SELCTL",
        "INTOL",
        "OUTTOL",
        "CLRSRF",
        "TPRINT",
        "OPSTOP",
        "STOP",
        "END",
        "LOADTL",
        "MULTAX",
        "CLPRNT",
        "DISPLY",
        "AUTOPS",
        "OPERATION",
        "TOOL",
        "REMARK",
        "INDIRV",
        "INDIRP",  # direction hints before a CIRCLE; the CIRCLE and its GOTO say it all
    }
)
FREE_TEXT = ("PARTNO", "PPRINT", "$$")  # records whose rest is free text, with or without /
REJECTED = {
    "TRACUT": ("transform", "TRACUT transforms the path: not supported"),
    "COPY": ("transform", "COPY repeats the path under a transform: not supported"),
    "INDEX": ("transform", "INDEX/COPY is not supported"),
    "ROTABL": ("rotary-axis", "rotary table moves are not supported (3-axis milling only)"),
    "ROTATE": ("rotary-axis", "rotary moves are not supported (3-axis milling only)"),
}
# records that carry no geometry (tool data, selections, CAM settings): skipped, named in one warning
NO_GEOMETRY = frozenset({"LOAD", "SELECT", "TRNTYP", "SEQNO", "SET", "PREFUN", "AUXFUN", "RETRCT"})
NO_GEOMETRY_PREFIX = ("CSI_SET_",)
MACHINE_CODE = re.compile(r"^\s*[GMXYZIJKFN]\s*[-+]?\d", re.I)  # INSERT text a control would execute
NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")
AXIS_TOL = 1e-6


class _Frame:
    """MSYS: the machine frame's origin (file units) and axes X, Y, Z = X × Y in the part's frame."""

    def __init__(self, origin: list[float], x: list[float], y: list[float]):
        self.origin = origin
        self.axes = (x, y, _cross(x, y))

    def point(self, p: list[float], scale: float) -> list[float]:
        """A point of the machine frame (mm) in the part's frame (mm)."""
        return [self.origin[k] * scale + self.vector(p)[k] for k in range(3)]

    def vector(self, v: list[float]) -> list[float]:
        x, y, z = self.axes
        return [v[0] * x[k] + v[1] * y[k] + v[2] * z[k] for k in range(3)]


def _cross(a: list[float], b: list[float]) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _msys(vals: list[float]) -> tuple[_Frame | None, tuple[str, str] | None]:
    """The frame of MSYS/x,y,z[,xi,xj,xk,yi,yj,yk] (None for the identity), or (code, what is
    wrong)."""
    if len(vals) not in (3, 9):
        return None, ("transform", f"MSYS takes 3 numbers (an origin) or 9 (origin, X axis, Y axis), got {len(vals)}")
    origin = vals[:3]
    x, y = (vals[3:6], vals[6:9]) if len(vals) == 9 else ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    dot = sum(a * b for a, b in zip(x, y, strict=True))
    if any(abs(math.sqrt(sum(c * c for c in v)) - 1) > 1e-6 for v in (x, y)) or abs(dot) > 1e-6:
        return None, ("transform", "MSYS: its X and Y axes are not orthogonal unit vectors")
    frame = _Frame(origin, x, y)
    z = frame.axes[2]
    if abs(z[0]) > AXIS_TOL or abs(z[1]) > AXIS_TOL or z[2] < 0:
        return None, (
            "apt-tool-axis",
            f"MSYS turns the machine's Z axis to ({', '.join(f'{c:.6g}' for c in z)}) in the part's frame: "
            "the tool would not come down the part's Z (3-axis, from +Z only)",
        )
    identity = [0, 0, 0, 1, 0, 0, 0, 1, 0]
    if all(abs(v - w) <= 1e-9 for v, w in zip([*origin, *x, *y], identity, strict=True)):
        return None, None
    return frame, None


class _Record:
    __slots__ = ("line", "col", "major", "args", "arg_cols")

    def __init__(self, line, col, major, args, arg_cols):
        self.line, self.col, self.major, self.args, self.arg_cols = line, col, major, args, arg_cols


def _records(lines: list[str], issues: list[ParseIssue]):
    """Logical records: `$` continuations joined, `$$` comments dropped."""
    buf, start, cols = "", 0, 0
    for ln, raw in enumerate(lines, start=1):
        cut = raw.find("$$")
        text = raw if cut < 0 else raw[:cut]
        body = text.rstrip()
        cont = body.endswith("$")
        if cont:
            body = body[:-1]
        if not buf:
            start = ln
            lead = len(body) - len(body.lstrip())
            cols = lead
        buf += body if buf else body.strip()
        if cont:
            continue
        if buf.strip():
            yield start, cols + 1, buf.strip()
        buf = ""
    if buf:
        issues.append(
            ParseIssue(start, 1, "apt-dangling-continuation", "the last record ends with $ but nothing follows")
        )


def _split(line: int, col: int, text: str) -> _Record:
    if "/" in text:
        major, _, rest = text.partition("/")
        args, arg_cols, pos = [], [], len(major) + 1
        for a in rest.split(","):
            arg_cols.append(col + pos + (len(a) - len(a.lstrip())))
            args.append(a.strip())
            pos += len(a) + 1
    else:
        major, args, arg_cols = text, [], []
    return _Record(line, col, " ".join(major.upper().split()), args, arg_cols)


def read_apt(
    text: str,
    units: str | None = None,
    reference: str = "tip",
    tool_radius: float | None = None,
    chord_tolerance: float = 0.001,
    limits: Limits = DEFAULT_LIMITS,
    cutter_comp: str | None = None,
    comp_wear: float = 0.0,
) -> Toolpath:
    """cutter_comp: what CUTCOM/LEFT|RIGHT means here — "wear": the CL points are the tool's
    path already and the control adds its wear only (`comp_wear` must be 0: no wear is
    simulated); else refused, naming the choice."""
    issues: list[ParseIssue] = []
    said: list[str] = []  # warnings met on the way
    cutcom_said = False
    lines = split_lines(text, limits, "apt")
    path = PathBuilder(limits, len(text))

    def room(rec, what: str):
        """What an expansion at this record asks before it makes its points (PathBuilder.reserve)."""
        return lambda n: path.reserve(n, rec.line, rec.col, what)

    scale = None if units is None else (INCH if units == "inch" else 1.0)
    file_units = None
    radius = None
    tools: list[Tool] = []  # every cutter the file defines, in order
    current = 0
    changes: list[tuple[int, int]] = []  # (first point, tool index)
    pos: list[float] | None = None
    rapid_next = False
    feed = math.nan
    circle = None  # (record, centre, axis, r) waiting for its GOTO
    nurbs: dict | None = None  # a NURBS record collecting its KNOT and CNTRL records
    frame: _Frame | None = None  # MSYS: the machine frame the CL data are in (None: the part's)
    cycle: AptCycle | None = None  # the drilling cycle GOTO records make holes of
    last_cycle: AptCycle | None = None  # for CYCLE/ON
    cycle_start = 0.0  # the level (mm) the tool was at when the cycle began: RTRCTO/AUTO
    blind_pecks: int | None = None  # the first line of a pecking cycle without its pecks
    skipped: dict[str, int] = {}  # records without geometry -> first line
    max_abs = limits.max_abs_coordinate

    def err(rec, code, msg, arg=None):
        col = rec.arg_cols[arg] if arg is not None and arg < len(rec.arg_cols) else rec.col
        issues.append(ParseIssue(rec.line, col, code, msg))
        if len(issues) >= limits.max_errors:
            raise ParseError(issues, "apt")

    def numbers(rec, lo, hi=None):
        hi = hi if hi is not None else len(rec.args)
        if len(rec.args) < lo or len(rec.args) > hi:
            want = f"{lo}" if lo == hi else f"{lo} to {hi}"
            err(rec, "apt-arguments", f"{rec.major} takes {want} numbers, got {len(rec.args)}")
            return None
        out = []
        for k, a in enumerate(rec.args):
            if not NUMBER.match(a):
                err(rec, "apt-number", f"{rec.major}: {a!r} is not a number", k)
                return None
            v = float(a)
            if not math.isfinite(v) or abs(v) > 1e9:
                err(rec, "apt-number", f"{rec.major}: {a} is out of range", k)
                return None
            out.append(v)
        return out

    def ready(rec) -> bool:
        if scale is None:
            err(rec, "apt-units-missing", "motion before UNITS: the units are unknown (give them in the request)")
            return False
        if radius is None and tool_radius is None:
            err(
                rec,
                "apt-tool-missing",
                "motion before CUTTER/TLDATA: the tool is unknown (give tool_radius in the request)",
            )
            return False
        return True

    def in_part(xyz):
        """A point of the file (its frame, its units) in the part's frame, mm."""
        assert scale is not None  # ready() said so
        t = [v * scale for v in xyz]
        return t if frame is None else frame.point(t, scale)

    def target_of(rec, xyz):
        return in_range(rec, in_part(xyz))

    def in_range(rec, t):
        for k in range(3):
            if abs(t[k]) > max_abs:
                err(rec, "coordinate-range", f"{'XYZ'[k]} = {t[k]:g} mm is outside +-{max_abs:g} mm", k)
                return None
        return t

    def check_axis(rec, ijk, first_arg):
        n = math.sqrt(sum(c * c for c in ijk))
        if n < 1e-12 or abs(ijk[0] / n) > AXIS_TOL or abs(ijk[1] / n) > AXIS_TOL or ijk[2] < 0:
            err(
                rec,
                "apt-tool-axis",
                f"tool axis ({', '.join(f'{c:g}' for c in ijk)}) is not +Z: 3-axis only",
                first_arg,
            )
            return False
        return True

    def end_nurbs():
        assert nurbs is not None and pos is not None
        ctrl = [pos, *nurbs["ctrl"]]
        try:
            knots, degree = clamped_knots(nurbs["knots"], len(ctrl))
        except ValueError as exc:
            err(nurbs["rec"], "apt-nurbs", f"NURBS: {exc}")
            return pos
        for p in spline_chords(ctrl, knots, degree, chord_tolerance, room(nurbs["rec"], "this NURBS")):
            path.add(p[0], p[1], p[2], False, feed, nurbs["rec"].line)
        return ctrl[-1]

    def drill(rec, t):
        """The moves of the cycle's hole at t (its point, part frame, mm); where the tool ends."""
        assert cycle is not None and scale is not None
        start = pos
        hole = cycle.hole(t[0], t[1], t[2], scale, cycle_start if start is not None else t[2])
        if start is None:  # the first place known: above the hole at its clearance
            start = [hole.x, hole.y, hole.clear]
            path.add(start[0], start[1], start[2], True, feed, rec.line, True)
        f = feed if cycle.feed is None else cycle.feed
        for x, y, z, rapid in hole_moves(cycle.code, hole, (start[0], start[1], start[2]), reserve=room(rec, "CYCLE")):
            path.add(x, y, z, rapid, f, rec.line)
        return [hole.x, hole.y, hole.clear]

    for line, col, text in _records(lines, issues):
        rec = _split(line, col, text)
        major = rec.major
        if nurbs is not None:
            if major == "KNOT":
                vals = numbers(rec, 1)
                nurbs["knots"] += vals or []
                continue
            if major == "CNTRL":
                vals = numbers(rec, 3, 4)
                if vals is not None and len(vals) == 4 and vals[3] != 1.0:
                    err(rec, "apt-nurbs", "CNTRL with a weight: rational CL curves are not supported", 3)
                elif vals is not None:
                    t = target_of(rec, vals[:3])
                    if t is not None:
                        nurbs["ctrl"].append(t)
                continue
            pos = end_nurbs()
            nurbs = None
        if circle is not None and major != "GOTO" and major not in IGNORED:
            err(circle[0], "apt-circle-without-goto", "CIRCLE is not followed by the GOTO that ends it")
            circle = None
        if major in IGNORED or major.split(" ", 1)[0] in FREE_TEXT:
            continue
        if major in NO_GEOMETRY or major.startswith(NO_GEOMETRY_PREFIX):
            skipped.setdefault(major, line)
            continue
        if major == "INSERT":
            text_ = ",".join(rec.args)
            if MACHINE_CODE.match(text_):
                err(rec, "insert", f"INSERT/{text_[:40]} passes machine code that cannot be checked")
            else:
                skipped.setdefault("INSERT (text)", line)
            continue
        if major == "CSYS":
            vals = numbers(rec, 12)
            identity = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0]
            if vals is not None and any(abs(v - w) > 1e-9 for v, w in zip(vals, identity, strict=True)):
                err(rec, "transform", "CSYS moves the coordinate system: only the identity is accepted")
            elif vals is not None:
                skipped.setdefault("CSYS (identity)", line)
            continue
        if major == "NURBS":
            if not ready(rec):
                continue
            if pos is None:
                err(rec, "position-unknown", "NURBS from an unknown position")
                continue
            nurbs = {"rec": rec, "knots": [], "ctrl": []}
            rapid_next = False
            continue
        if major == "MSYS":
            vals = numbers(rec, 3, 9)
            if vals is not None:
                frame, problem = _msys(vals)
                if problem is not None:
                    err(rec, *problem)
            continue
        if major == "CYCLE":
            try:
                parsed = parse_cycle(rec.args)
            except CycleError as exc:
                err(rec, "canned-cycle", str(exc), exc.arg)
                continue
            if parsed == "OFF":
                cycle = None
            elif parsed == "ON":
                if last_cycle is None:
                    err(rec, "canned-cycle", "CYCLE/ON with no cycle defined before it")
                cycle = last_cycle
            elif isinstance(parsed, AptCycle):
                cycle = last_cycle = parsed
                if parsed.pecks_unknown and blind_pecks is None:
                    blind_pecks = line
            if cycle is not None and pos is not None:
                cycle_start = pos[2]
            continue
        if major == "CUTCOM" and [a.upper() for a in rec.args] == ["OFF"]:
            continue  # the compensation's end: nothing to refuse
        if major == "CUTCOM" and cutter_comp == "wear" and comp_wear == 0.0:
            if not cutcom_said:
                said.append(f"line {rec.line}: CUTCOM taken as the wear only (cutter_comp=wear): the CL points are "
                                "the tool's path")  # fmt: skip
                cutcom_said = True
            continue
        if major == "CUTCOM":
            why = (
                "comp_wear with CUTCOM is not simulated on an APT file"
                if cutter_comp == "wear"
                else "CUTCOM/"
                + ",".join(rec.args)[:20]
                + ": the control's offset of a contour is not simulated for APT "
                "yet; if the CL points are the tool's path already (the CAM's computer compensation, CUTCOM for the "
                "wear), give cutter_comp=wear"
            )
            err(rec, "cutter-compensation", why)
            continue
        if major in REJECTED:
            err(rec, *REJECTED[major])
            continue
        if major in ("UNITS", "UNIT"):  # CAMWorks writes UNIT
            u = rec.args[0].upper() if len(rec.args) == 1 else ""
            if u not in ("MM", "INCHES", "INCH"):
                err(rec, "apt-units", f"{major}/{','.join(rec.args)}: expected MM or INCHES", 0)
                continue
            u = "mm" if u == "MM" else "inch"
            if units is not None and u != units:
                err(rec, "units-conflict", f"the file says {u}, the request says {units}", 0)
                continue
            if file_units is not None and u != file_units:
                err(rec, "units-change", "units change in the middle of the file", 0)
                continue
            file_units, scale = u, (INCH if u == "inch" else 1.0)
        elif major in ("CUTTER", "TLDATA"):
            args = rec.args
            off = 0
            if major == "TLDATA":
                if not args or args[0].upper() != "MILL":
                    err(rec, "apt-tool", "TLDATA: only MILL tools are supported", 0)
                    continue
                off = 1
            vals = numbers(_Record(rec.line, rec.col, major, args[off:], rec.arg_cols[off:]), 1, 16)
            if vals is None:
                continue
            d = vals[0]
            if d <= 0:
                err(rec, "apt-tool", f"{major}: diameter must be > 0, got {d:g}", off)
                continue
            if scale is None:
                err(rec, "apt-units-missing", f"{major} before UNITS: its size has no unit")
                continue
            try:  # lengths scaled, the taper's angle (the fifth) not
                if major == "TLDATA":
                    tool = tool_from_tldata([v * scale if k != 3 else v for k, v in enumerate(vals)])
                else:
                    tool = tool_from_apt([v * scale if k != 4 else v for k, v in enumerate(vals)])
            except ParameterError as exc:
                err(rec, "apt-tool", f"{major}: {exc.message}", off)
                continue
            r = tool.rho_max
            if tool_radius is not None and tool.shape == "ball" and abs(r - tool_radius) > 1e-6:
                err(
                    rec,
                    "tool-radius-conflict",
                    f"the file's tool radius {r:g} mm differs from the request's {tool_radius:g} mm",
                    off,
                )
                continue
            if not tools or tool != tools[current]:
                if tool not in tools:
                    tools.append(tool)
                current = tools.index(tool)
                changes.append((len(path), current))
            radius = r
        elif major == "RAPID":
            rapid_next = True
        elif major == "FEDRAT":
            words = [a.upper() for a in rec.args]
            nums = [a for a in rec.args if NUMBER.match(a)]
            minors = [w for w in words if not NUMBER.match(w)]
            if len(nums) != 1 or len(minors) > 1 or (minors and minors[0] not in ("MMPM", "IPM")):
                err(
                    rec, "apt-feed-units", f"FEDRAT/{','.join(rec.args)}: expected a feed and optionally MMPM or IPM", 0
                )
                continue
            f = float(nums[0])
            if minors:
                f *= INCH if minors[0] == "IPM" else 1.0
            elif scale is not None:
                f *= scale
            feed = f
        elif major == "FROM":
            vals = numbers(rec, 3, 6)
            if vals is None or not ready(rec):
                continue
            if len(vals) == 6 and not check_axis(rec, vals[3:], 3):
                continue
            t = target_of(rec, vals[:3])
            if t is None:
                continue
            path.add(t[0], t[1], t[2], True, feed, rec.line, True)
            pos = t
        elif major in ("GOTO", "GODLTA"):
            vals = numbers(rec, 1 if major == "GODLTA" else 3, 6)
            if vals is None or not ready(rec):
                continue
            if major == "GODLTA":
                if pos is None:
                    err(rec, "position-unknown", "GODLTA from an unknown position")
                    continue
                delta = [0.0, 0.0, vals[0]] if len(vals) == 1 else vals[:3]
                if len(vals) == 2:
                    err(rec, "apt-arguments", "GODLTA takes 1 or 3 numbers")
                    continue
                assert scale is not None  # ready() said so
                d = [v * scale for v in delta]
                d = d if frame is None else frame.vector(d)
                t = in_range(rec, [pos[k] + d[k] for k in range(3)])
            else:
                if len(vals) not in (3, 6):
                    err(rec, "apt-arguments", f"GOTO takes x,y,z or x,y,z,i,j,k, got {len(vals)} numbers")
                    continue
                if len(vals) == 6 and not check_axis(rec, vals[3:], 3):
                    continue
                t = target_of(rec, vals[:3])
            if t is None:
                continue
            if cycle is not None:
                if circle is not None:
                    err(circle[0], "canned-cycle", "CIRCLE inside a drilling cycle")
                    circle = None
                pos = drill(rec, t)
                rapid_next = False
                continue
            if pos is None:
                path.add(t[0], t[1], t[2], rapid_next, feed, rec.line, True)
            elif circle is not None:
                pts = _circle(circle, pos, t, chord_tolerance, err, scale, room(rec, "this CIRCLE"))
                if pts is not None:
                    for p in pts:
                        path.add(p[0], p[1], p[2], False, feed, rec.line)
            else:
                path.add(t[0], t[1], t[2], rapid_next, feed, rec.line)
            circle = None
            rapid_next = False
            pos = t
        elif major == "CIRCLE":
            vals = numbers(rec, 6, 16)  # six numbers: the radius is the start point's (CAMWorks)
            if vals is None or not ready(rec):
                continue
            if pos is None:
                err(rec, "position-unknown", "CIRCLE from an unknown position")
                continue
            axis = vals[3:6] if frame is None else frame.vector(vals[3:6])
            n = math.sqrt(sum(c * c for c in axis))
            big = max(range(3), key=lambda k: abs(axis[k]))
            if n < 1e-12 or any(abs(axis[k] / n) > AXIS_TOL for k in range(3) if k != big):
                err(rec, "apt-circle-axis", "CIRCLE axis must be along X, Y or Z of the part", 3)
                continue
            circle = (
                rec,
                in_part(vals[:3]),
                big,
                axis[big] > 0,
                vals[6] * scale if len(vals) > 6 else None,
            )
        else:
            err(rec, "apt-unknown-record", f"unknown record {major}")
    if nurbs is not None:
        end_nurbs()
    if circle is not None:
        err(circle[0], "apt-circle-without-goto", "CIRCLE is not followed by the GOTO that ends it")
    if issues:
        raise ParseError(issues, "apt")
    if len(path) == 0:
        raise ParseError([ParseIssue(max(1, len(lines)), 1, "no-motion", "the file has no GOTO or FROM")], "apt")
    warnings = said
    if blind_pecks is not None:
        warnings.append(
            f"line {blind_pecks}: a pecking cycle without its peck depth: each hole taken as one feed to "
            "its bottom (the same hole; the pecks move inside it)"
        )
    if skipped:
        named = ", ".join(f"{k} (line {v})" for k, v in sorted(skipped.items(), key=lambda kv: kv[1]))
        warnings.append(f"records without geometry, skipped: {named}")
    named_tools = None
    if len(tools) > 1 or (tools and tools[0].shape != "ball"):
        named_tools = tools
    return path.build(
        reference=reference,
        tool_radius=tools[0].rho_max if tools else tool_radius,
        tools=named_tools,
        tool=tool_indices(changes, len(path)) if named_tools else None,
        source_format="apt",
        source_units=file_units or units or "mm",
        warnings=warnings,
    )


def _circle(circle, start, end, tol, err, scale, reserve=None):
    rec, centre, big, positive, r = circle
    axes = {2: (0, 1, 2), 1: (2, 0, 1), 0: (1, 2, 0)}[big]
    a, b, _ = axes
    c2 = (centre[a], centre[b])
    r0 = math.hypot(start[a] - c2[0], start[b] - c2[1])
    r1 = math.hypot(end[a] - c2[0], end[b] - c2[1])
    r = r0 if r is None else r
    for rr, what in ((r0, "start"), (r1, "end")):
        if abs(rr - r) > 0.005 and abs(rr - r) > 0.001 * r:
            err(
                rec,
                "arc-radius-mismatch",
                f"CIRCLE radius {r:.6g} mm but its {what} point is {rr:.6g} mm from the centre",
            )
            return None
    full = math.hypot(end[a] - start[a], end[b] - start[b]) < 1e-9
    return arc_chords(start, end, c2, axes, positive, full, tol, reserve=reserve)


def write_apt(path: Toolpath, digits: int = 4, partno: str = "MILLCERT") -> str:
    """APT CLDATA (mm) of a toolpath; its tool (CUTTER/D,r) when known."""
    fmt = f"{{:.{digits}f}}"
    out = [f"PARTNO/{partno}", "UNITS/MM"]
    if path.tools and len(path.tools) == 1 and path.tools[0].shape in ("flat", "bull"):
        t = path.tools[0]
        out.append(f"CUTTER/{fmt.format(t.diameter)},{fmt.format(t.corner_radius)}")
    elif path.tool_radius:
        d = 2 * path.tool_radius
        out.append(f"CUTTER/{fmt.format(d)},{fmt.format(path.tool_radius)}")
    out.append("MULTAX/OFF")
    last_feed = None
    for i, (p, rapid, brk) in enumerate(zip(path.points, path.rapid, path.breaks, strict=True)):
        f = path.feed[i]
        if rapid or brk:
            out.append("RAPID")
        elif f == f and f != last_feed:
            out.append(f"FEDRAT/MMPM,{f:g}")
            last_feed = f
        out.append(f"GOTO/{fmt.format(p[0])},{fmt.format(p[1])},{fmt.format(p[2])}")
    out.append("FINI")
    return "\n".join(out) + "\n"
