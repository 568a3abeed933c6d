"""RS274 / ISO 6983 G-code reader (Fanuc and LinuxCNC style) and writer.

Strict: everything the reader does not understand is a `ParseIssue` with line and column —
cutter compensation, canned cycles, transforms, subprograms, variables, rotary axes,
inverse-time feed, repeated words, modal-group conflicts, malformed numbers, long lines,
unclosed comments — never skipped, never guessed. Arcs (G2/G3, I J K or R, planes
G17/G18/G19, helical) are cut into chords within `chord_tolerance`. The programmed point
is the tool tip unless the caller says it is the ball centre.
"""

from __future__ import annotations

import math
import re

from service.errors import LimitError, ParseError, ParseIssue
from service.toolpath.formats.arcs import arc_chords
from service.toolpath.formats.text import split_lines
from service.toolpath.model import DEFAULT_LIMITS, INCH, Limits, PathBuilder, Toolpath

TOKEN = re.compile(r"\s*(?:([A-Za-z])[ \t]*([+-]?(?:\d+\.?\d*|\.\d+))?|(\S))")
MAX_NUMBER = 1e9
# the dominant block of CAM output: [N] [G0|G1] [X] [Y] [Z] [F], in that order, read with a
# loose number pattern (float() rejects "1.2.3", and such a line goes through the general
# reader, which reports it); anything else goes through the general reader too
_NUM = r"([+-]?[0-9.]+)"
FAST = re.compile(
    rf"[ \t]*(?:[Nn][0-9]+[ \t]*)?(?:[Gg]0?([01])(?![0-9.])[ \t]*)?(?:[Xx]{_NUM}[ \t]*)?(?:[Yy]{_NUM}[ \t]*)?"
    rf"(?:[Zz]{_NUM}[ \t]*)?(?:[Ff]{_NUM}[ \t]*)?"
)
# G codes in tenths (G90.1 -> 901): modal group of the accepted ones
G_GROUP = {
    0: "motion",
    10: "motion",
    20: "motion",
    30: "motion",
    800: "motion",
    170: "plane",
    180: "plane",
    190: "plane",
    200: "units",
    210: "units",
    900: "distance",
    910: "distance",
    901: "arc_distance",
    911: "arc_distance",
    400: "cutter_comp",
    490: "tool_length",
    540: "coordinate_system",
    610: "path_control",
    640: "path_control",
    940: "feed_mode",
    690: "rotation",
    500: "scaling",
    40: "dwell",
}
G_REJECT = {
    410: ("cutter-compensation", "cutter radius compensation (G41) is not supported: send the compensated CL path"),
    420: ("cutter-compensation", "cutter radius compensation (G42) is not supported: send the compensated CL path"),
    430: ("tool-length-offset", "tool length offset (G43) is not supported: send tool-tip or ball-centre coordinates"),
    680: ("transform", "coordinate rotation (G68) is not supported"),
    510: ("transform", "scaling (G51) is not supported"),
    520: ("transform", "local coordinate system (G52) is not supported"),
    920: ("transform", "coordinate system setting (G92) is not supported"),
    921: ("transform", "G92.1 is not supported"),
    922: ("transform", "G92.2 is not supported"),
    923: ("transform", "G92.3 is not supported"),
    930: ("inverse-time", "inverse-time feed (G93) is not supported"),
    950: ("unsupported-code", "feed per revolution (G95) is not supported"),
    280: ("unsupported-code", "return to home (G28) goes through machine positions the file does not give"),
    300: ("unsupported-code", "return to second home (G30) goes through machine positions the file does not give"),
    550: ("work-offset", "work offset G55 is not defined by the file; only G54 (the part frame) is accepted"),
    560: ("work-offset", "work offset G56 is not defined by the file; only G54 (the part frame) is accepted"),
    570: ("work-offset", "work offset G57 is not defined by the file; only G54 (the part frame) is accepted"),
    580: ("work-offset", "work offset G58 is not defined by the file; only G54 (the part frame) is accepted"),
    590: ("work-offset", "work offset G59 is not defined by the file; only G54 (the part frame) is accepted"),
}
for _c in (730, 740, 760, *range(810, 900, 10)):
    G_REJECT[_c] = ("canned-cycle", f"canned cycle G{_c // 10} is not supported: send it expanded into moves")

M_GROUP = {
    0: "stop",
    1: "stop",
    2: "stop",
    30: "stop",
    3: "spindle",
    4: "spindle",
    5: "spindle",
    6: "tool_change",
    7: "coolant",
    8: "coolant",
    9: "coolant",
}
M_REJECT = {
    98: ("subprogram", "subprogram call (M98) is not supported"),
    99: ("subprogram", "subprogram return (M99) is not supported"),
}

VALUE_WORDS = frozenset("XYZIJKRFSTPDH")  # D and H only so that G41/G43 are named first
LETTER_REJECT = {
    "O": ("subprogram", "program numbers and subprograms (O words) are not supported"),
    "A": ("rotary-axis", "rotary axis A is not supported (3-axis milling only)"),
    "B": ("rotary-axis", "rotary axis B is not supported (3-axis milling only)"),
    "C": ("rotary-axis", "rotary axis C is not supported (3-axis milling only)"),
    "U": ("extra-axis", "axis U is not supported"),
    "V": ("extra-axis", "axis V is not supported"),
    "W": ("extra-axis", "axis W is not supported"),
}
CHAR_REJECT = {
    "#": ("variable", "variables (#) are not supported"),
    "[": ("expression", "expressions ([ ]) are not supported"),
    "/": ("block-delete", "block delete (/) is not supported: the path would depend on a switch"),
}
# plane -> (first axis, second axis, normal axis) as indices into (x, y, z); right-handed
PLANES = {170: (0, 1, 2), 180: (2, 0, 1), 190: (1, 2, 0)}
OFFSET_LETTER = {0: "I", 1: "J", 2: "K"}


class _Issues:
    def __init__(self, limits: Limits):
        self.items: list[ParseIssue] = []
        self.limits = limits

    def add(self, line: int, col: int, code: str, msg: str) -> None:
        self.items.append(ParseIssue(line, col, code, msg))
        if len(self.items) >= self.limits.max_errors:
            raise ParseError(self.items, "gcode")


def _strip_comments(raw: str, ln: int, issues: _Issues) -> str | None:
    """The line without ( ) and ; comments, or None after an issue was recorded."""
    out = []
    i, n = 0, len(raw)
    while i < n:
        ch = raw[i]
        if ch == ";":
            break
        if ch == "(":
            j = raw.find(")", i + 1)
            if j < 0:
                issues.add(ln, i + 1, "unclosed-comment", "comment opened with ( is not closed on this line")
                return None
            nested = raw.find("(", i + 1, j)
            if nested >= 0:
                issues.add(ln, nested + 1, "nested-comment", "a comment cannot contain (")
                return None
            out.append(" " * (j - i + 1))  # keep columns
            i = j + 1
            continue
        if ch == ")":
            issues.add(ln, i + 1, "unmatched-parenthesis", ") without (")
            return None
        out.append(ch)
        i += 1
    return "".join(out)


def read_gcode(
    text: str,
    units: str | None = None,
    reference: str = "tip",
    chord_tolerance: float = 0.001,
    limits: Limits = DEFAULT_LIMITS,
) -> Toolpath:
    """Read G-code text into a Toolpath (mm).

    units : "mm" or "inch" when the caller knows them; the file's G20/G21 must agree.
    """
    issues = _Issues(limits)
    lines = split_lines(text, limits, "gcode")
    path = PathBuilder()
    add = path.add
    pos = [0.0, 0.0, 0.0]
    known = [False, False, False]
    all_known = False
    motion: int | None = None
    absolute, arc_absolute = True, False
    plane = 170
    file_units: str | None = None
    scale: float | None = None
    feed = math.nan
    ended = False
    percent_open = False
    percent_closed = False
    first_content = True
    warnings: list[str] = []
    max_abs = limits.max_abs_coordinate
    max_points = limits.max_points
    findall = TOKEN.findall

    fast = FAST.fullmatch
    ax, ay, az = path.x.append, path.y.append, path.z.append
    arap, afeed, aline, abrk = path.rapid.append, path.feed.append, path.line.append, path.brk.append
    for ln, raw in enumerate(lines, start=1):
        m = fast(raw)
        if m is not None and all_known and scale is not None and not ended and not percent_closed:
            g, xs, ys, zs, fs = m.groups()
            mode = motion if g is None else (0 if g == "0" else 10)
            if (xs or ys or zs) and (mode == 0 or mode == 10):
                x, y, z = pos
                try:
                    if absolute:
                        if xs is not None:
                            x = float(xs) * scale
                        if ys is not None:
                            y = float(ys) * scale
                        if zs is not None:
                            z = float(zs) * scale
                    else:
                        if xs is not None:
                            x += float(xs) * scale
                        if ys is not None:
                            y += float(ys) * scale
                        if zs is not None:
                            z += float(zs) * scale
                    f = feed if fs is None else float(fs)
                except ValueError:
                    f = -1.0  # not a number: the general reader says where
                if (
                    -max_abs <= x <= max_abs
                    and -max_abs <= y <= max_abs
                    and -max_abs <= z <= max_abs
                    and 0 <= f <= MAX_NUMBER
                ):
                    feed = f
                    motion = mode
                    pos = [x, y, z]
                    ax(x)
                    ay(y)
                    az(z)
                    arap(mode == 0)
                    afeed(f * scale)
                    aline(ln)
                    abrk(False)
                    if len(path.x) > max_points:
                        raise LimitError("max_points", f"the toolpath has more than {max_points} points")
                    continue
        stripped = raw.strip()
        if not stripped:
            continue
        if percent_closed:
            issues.add(ln, raw.find(stripped[0]) + 1, "after-percent", "content after the closing %")
            break
        if stripped[0] == "%":
            if stripped != "%" and not stripped[1:].lstrip().startswith("("):
                issues.add(ln, 2, "percent-line", "a % line holds nothing but %")
            if first_content:
                percent_open = True
            elif percent_open:
                percent_closed = True
            else:
                issues.add(ln, 1, "unmatched-percent", "closing % without an opening % on the first line")
            first_content = False
            continue
        first_content = False
        if "(" in raw or ";" in raw or ")" in raw:
            body = _strip_comments(raw, ln, issues)
            if body is None:
                continue
        else:
            body = raw
        toks = findall(body)
        if not toks:
            continue
        words: dict[str, float] = {}
        widx: dict[str, int] = {}  # letter -> token ordinal, for columns
        gcodes: list[tuple[int, int]] = []  # (code in tenths, token ordinal)
        mcodes: list[tuple[int, int]] = []
        bad = False
        for t, (letter, num, junk) in enumerate(toks):
            if junk or not num:
                col = _tok_col(body, t)
                if junk:
                    why, msg = CHAR_REJECT.get(junk, ("unexpected-character", f"unexpected character {junk!r}"))
                    issues.add(ln, col, why, msg)
                else:
                    up = letter.upper()
                    if up in LETTER_REJECT:
                        issues.add(ln, col, *LETTER_REJECT[up])
                    else:
                        issues.add(ln, col, "missing-number", f"letter {up} without a number")
                bad = True
                break
            up = letter.upper()
            if up in VALUE_WORDS:
                if up in words:
                    issues.add(ln, _tok_col(body, t), "repeated-word", f"word {up} appears twice in the block")
                    bad = True
                    break
                v = float(num)
                if abs(v) > MAX_NUMBER:
                    issues.add(ln, _tok_col(body, t), "number-range", f"{up}{num} is out of range")
                    bad = True
                    break
                words[up] = v
                widx[up] = t
            elif up == "G":
                gcodes.append((int(round(float(num) * 10)), t))
            elif up == "M":
                mcodes.append((int(round(float(num) * 10)), t))
            elif up == "N":
                if "." in num or num[0] in "+-":
                    issues.add(ln, _tok_col(body, t), "bad-number", f"line number N{num} is not a whole number")
                    bad = True
                    break
            elif up in LETTER_REJECT:
                issues.add(ln, _tok_col(body, t), *LETTER_REJECT[up])
                bad = True
                break
            else:
                issues.add(ln, _tok_col(body, t), "unsupported-word", f"word {up} is not supported")
                bad = True
                break
        if bad:
            continue

        def colw(letters: str, widx: dict[str, int] = widx, body: str = body) -> int:
            ts = [widx[k] for k in letters if k in widx]
            return _tok_col(body, min(ts)) if ts else 1

        def colg(code: int, gcodes: list[tuple[int, int]] = gcodes, body: str = body) -> int:
            return next((_tok_col(body, t) for c, t in gcodes if c == code), 1)

        # modal groups: accepted codes, one per group
        groups: dict[str, int] = {}
        for code, col in gcodes:
            if code in G_REJECT:
                issues.add(ln, _tok_col(body, col), *G_REJECT[code])
                bad = True
                break
            grp = G_GROUP.get(code)
            if grp is None:
                issues.add(ln, _tok_col(body, col), "unsupported-code", f"G{_fmt_code(code)} is not supported")
                bad = True
                break
            if grp in groups:
                issues.add(
                    ln,
                    _tok_col(body, col),
                    "modal-group",
                    f"G{_fmt_code(groups[grp])} and G{_fmt_code(code)} are in the same modal group ({grp})",
                )
                bad = True
                break
            groups[grp] = code
        mgroups: dict[str, int] = {}
        for code, col in mcodes:
            if bad:
                break
            mc = code // 10 if code % 10 == 0 else None
            if mc in M_REJECT:
                issues.add(ln, _tok_col(body, col), *M_REJECT[mc])
                bad = True
            elif mc not in M_GROUP:
                issues.add(ln, _tok_col(body, col), "unsupported-code", f"M{_fmt_code(code)} is not supported")
                bad = True
            elif M_GROUP[mc] in mgroups:
                issues.add(
                    ln,
                    _tok_col(body, col),
                    "modal-group",
                    f"M{mgroups[M_GROUP[mc]]} and M{mc} are in the same modal group",
                )
                bad = True
            else:
                mgroups[M_GROUP[mc]] = mc
        if bad:
            continue
        for word in "DH":
            if word in words:
                issues.add(ln, colw(word), "unsupported-word", f"word {word} (tool offset number) is not supported")
                bad = True
                break
        if bad:
            continue
        if "F" in words:
            if words["F"] < 0:
                issues.add(ln, colw("F"), "bad-feed", "feed rate F must not be negative")
                continue
            feed = words["F"]  # in file units per minute; scaled when units are known
        if "units" in groups:
            u = "inch" if groups["units"] == 200 else "mm"
            if units is not None and u != units:
                issues.add(ln, colg(groups["units"]), "units-conflict", f"the file says {u}, the request says {units}")
                continue
            if scale is not None and file_units is not None and u != file_units:
                issues.add(ln, colg(groups["units"]), "units-change", "units change in the middle of the program")
                continue
            file_units = u
            scale = INCH if u == "inch" else 1.0
        if "plane" in groups:
            plane = groups["plane"]
        if "distance" in groups:
            absolute = groups["distance"] == 900
        if "arc_distance" in groups:
            arc_absolute = groups["arc_distance"] == 901
        if "dwell" in groups:
            if "P" not in words:
                issues.add(ln, colg(40), "dwell-without-p", "G4 needs its dwell time P")
                continue
            if any(k in words for k in "XYZIJKR"):
                issues.add(ln, colg(40), "dwell-with-axes", "G4 takes no axis words")
                continue
            continue
        if "P" in words and groups.get("path_control") != 640:
            issues.add(ln, colw("P"), "unsupported-word", "word P is only accepted with G4 or G64")
            continue
        if "motion" in groups:
            motion = None if groups["motion"] == 800 else groups["motion"]
        has_axes = "X" in words or "Y" in words or "Z" in words
        has_arc_words = "I" in words or "J" in words or "K" in words or "R" in words
        if not has_axes and not has_arc_words:
            if "stop" in mgroups and mgroups["stop"] in (2, 30):
                ended = True
            continue
        if ended:
            issues.add(ln, 1, "after-end", "motion after the end of the program (M2/M30)")
            continue
        if motion is None:
            issues.add(ln, colw("XYZIJKR"), "no-motion-mode", "coordinates without a motion mode (G0, G1, G2 or G3)")
            continue
        if has_arc_words and motion in (0, 10):
            issues.add(ln, colw("IJKR"), "arc-word-without-arc", "I, J, K or R given outside an arc (G2/G3)")
            continue
        if scale is None:
            if units is None:
                issues.add(
                    ln,
                    colw("XYZIJKR"),
                    "units-missing",
                    "no G20/G21 before the first move: the units are unknown (give them in the request)",
                )
                break
            scale = INCH if units == "inch" else 1.0
            file_units = units
        target = list(pos)
        tknown = list(known)
        for k, letter in enumerate("XYZ"):
            if letter in words:
                v = words[letter] * scale
                if absolute:
                    target[k], tknown[k] = v, True
                elif known[k]:
                    target[k] = pos[k] + v
                else:
                    issues.add(ln, colw(letter), "position-unknown", f"incremental {letter} from an unknown position")
                    bad = True
                    break
                if abs(target[k]) > max_abs:
                    issues.add(
                        ln, colw(letter), "coordinate-range", f"{letter} = {target[k]:g} mm is outside +-{max_abs:g} mm"
                    )
                    bad = True
                    break
        if bad:
            continue
        fmm = feed * scale
        if not all(tknown):
            if motion != 0:
                missing = ", ".join("XYZ"[k] for k in range(3) if not tknown[k])
                issues.add(
                    ln,
                    colw("XYZ"),
                    "position-unknown",
                    f"feed move from an unknown position: {missing} not given before",
                )
                continue
            pos, known = target, tknown
            continue
        if not all_known:
            # the path starts at the first fully known position; the move that reached it
            # came from an unknown place and cannot be simulated
            if any(known):
                warnings.append(f"line {ln}: the path starts here; the moves before it reach no known position")
            all_known = True
            pos, known = target, tknown
            add(target[0], target[1], target[2], motion == 0, fmm, ln, True)
            if motion in (20, 30):
                issues.add(ln, 1, "position-unknown", "arc from an unknown position")
            continue
        if motion in (0, 10):
            add(target[0], target[1], target[2], motion == 0, fmm, ln)
        else:
            pts = _arc(ln, colw, words, pos, target, motion == 30, plane, arc_absolute, scale, chord_tolerance, issues)
            if pts is None:
                continue
            for p in pts:
                add(p[0], p[1], p[2], False, fmm, ln)
        pos = target
        if len(path) > limits.max_points:
            raise LimitError("max_points", f"the toolpath has more than {limits.max_points} points")
        if "stop" in mgroups and mgroups["stop"] in (2, 30):
            ended = True

    if percent_open and not percent_closed and not issues.items:
        issues.add(len(lines), 1, "unclosed-percent", "the program opened with % is not closed by %")
    if issues.items:
        raise ParseError(issues.items, "gcode")
    if len(path) == 0:
        raise ParseError(
            [ParseIssue(max(1, len(lines)), 1, "no-motion", "the program has no move from a known position")], "gcode"
        )
    return path.build(reference=reference, source_format="gcode", source_units=file_units or "mm", warnings=warnings)


def _arc(ln, colw, words, start, end, ccw, plane, arc_absolute, scale, tol, issues):
    axes = PLANES[plane]
    a, b, nrm = axes
    name = {170: "G17", 180: "G18", 190: "G19"}[plane]
    allowed = {OFFSET_LETTER[a], OFFSET_LETTER[b]}
    wrong = [k for k in "IJK" if k in words and k not in allowed]
    if wrong:
        issues.add(ln, colw(wrong[0]), "arc-plane", f"{wrong[0]} is not an offset of the {name} plane")
        return None
    has_r = "R" in words
    has_ijk = any(k in words for k in allowed)
    if has_r and has_ijk:
        issues.add(ln, colw("R"), "arc-r-and-ijk", "an arc takes either R or I J K, not both")
        return None
    if not has_r and not has_ijk:
        issues.add(ln, colw("XYZ") or 1, "arc-centre-missing", "arc without I J K or R")
        return None
    same = math.hypot(end[a] - start[a], end[b] - start[b]) < 1e-9
    if has_r:
        r = words["R"] * scale
        if same:
            issues.add(ln, colw("R"), "arc-full-circle-r", "a full circle cannot be given by R: use I J K")
            return None
        if abs(r) < 1e-9:
            issues.add(ln, colw("R"), "arc-radius", "arc radius R is zero")
            return None
        ma, mb = (start[a] + end[a]) / 2, (start[b] + end[b]) / 2
        da, db = end[a] - start[a], end[b] - start[b]
        d = math.hypot(da, db)
        h2 = r * r - d * d / 4
        if h2 < -(0.005**2) and d / 2 - abs(r) > 0.005:
            issues.add(ln, colw("R"), "arc-radius", f"R = {abs(r):g} mm is smaller than half the chord ({d / 2:g} mm)")
            return None
        h = math.sqrt(max(h2, 0.0))
        # left of the chord for a counter-clockwise arc under 180 deg; R < 0 takes the other side
        side = (1 if ccw else -1) * (1 if r > 0 else -1)
        centre = (ma - side * h * db / d, mb + side * h * da / d)
        return arc_chords(start, end, centre, axes, ccw, False, tol)
    oa = words.get(OFFSET_LETTER[a], 0.0) * scale
    ob = words.get(OFFSET_LETTER[b], 0.0) * scale
    centre = (oa, ob) if arc_absolute else (start[a] + oa, start[b] + ob)
    r0 = math.hypot(start[a] - centre[0], start[b] - centre[1])
    r1 = math.hypot(end[a] - centre[0], end[b] - centre[1])
    if r0 < 1e-9:
        issues.add(ln, colw("IJK"), "arc-radius", "arc centre at its start point (radius zero)")
        return None
    if abs(r1 - r0) > 0.005 and abs(r1 - r0) > 0.001 * r0:
        issues.add(
            ln,
            colw("IJK"),
            "arc-radius-mismatch",
            f"start radius {r0:.6g} mm and end radius {r1:.6g} mm differ by {abs(r1 - r0):.4g} mm",
        )
        return None
    return arc_chords(start, end, centre, axes, ccw, same, tol)


def _fmt_code(code: int) -> str:
    return str(code // 10) if code % 10 == 0 else f"{code // 10}.{code % 10}"


def _tok_col(body: str, ordinal: int) -> int:
    """1-based column of the token with this ordinal (computed only when reporting)."""
    for k, m in enumerate(TOKEN.finditer(body)):
        if k == ordinal:
            return (m.start(1) if m.group(1) else m.start(3)) + 1
    return 1


# ---------------------------------------------------------------------------- writer


def write_gcode(path: Toolpath, digits: int = 4, line_numbers: bool = False, feed: float | None = None) -> str:
    """G-code (G21, G90, G17) of a toolpath: G0 for rapids, G1 for feed moves; a pass break
    is a rapid to the new pass start (so it reads back as a rapid move)."""
    fmt = f"{{:.{digits}f}}"
    out = ["%", "(millcert toolpath, reference " + path.reference + ")", "G21 G90 G17 G40 G49 G54"]
    last_mode = None
    last_feed = None
    for i, (p, rapid, brk) in enumerate(zip(path.points, path.rapid, path.breaks, strict=True)):
        mode = "G0" if (rapid or brk) else "G1"
        words = []
        if mode != last_mode:
            words.append(mode)
            last_mode = mode
        words += [f"X{fmt.format(p[0])}", f"Y{fmt.format(p[1])}", f"Z{fmt.format(p[2])}"]
        f = feed if feed is not None else path.feed[i]
        if mode == "G1" and f == f and f != last_feed:
            words.append(f"F{f:g}")
            last_feed = f
        if line_numbers:
            words.insert(0, f"N{10 * (i + 1)}")
        out.append(" ".join(words))
    out += ["M30", "%"]
    return "\n".join(out) + "\n"
