"""Heidenhain conversational (Klartext, TNC) reader; its blocks and the writer are in klartext.py.

Strict like the G-code reader: every block it does not understand is a `ParseIssue` with line
and column. What a program is taken to mean:
- `BEGIN PGM name MM|INCH` … `END PGM`; block numbers; `;` and `*` comments; `~` continues a block;
- `L` lines with X Y Z (absolute) or IX IY IZ (incremental), `R0` (RL/RR, radius compensation,
  are refused), `F`, `FMAX`/`F MAX` (rapid), `FQn` (a Q parameter set by `FN 0`), `FAUTO`;
- `CC` (circle centre; IX IY from the last position), `C … DR±` (arc about CC), `CR … R± DR±`
  (arc by radius: R+ the shorter, R- the longer), `CT` (arc tangent to the last element),
  `CP IPA± [IZ] DR±` (polar arc, helical with IZ), `LP PR PA` / `IPR IPA` (polar line about
  CC); `RND R` and `CHF L` between two lines (the lines shortened, the rounding arc or the
  chamfer put in); arcs cut into chords within the tolerance;
- `M91`/`M92`: the block's coordinates are machine positions the file does not give: the axes
  named become unknown, and the path resumes (a new pass, with a warning) where all are known;
- `CYCL DEF 200`/`203` (drilling, with Q200–Q213, Q256) called by `M99` or `CYCL CALL`, expanded:
  rapid to the set-up clearance above the surface (Q203 + Q200), pecks of Q202 (203: less Q212
  each, down to Q205) fed at Q206, between pecks back to the set-up clearance and down again to
  the set-up clearance above the depth reached (203 with Q213 > 0: Q256 back, a full retract every
  Q213 breaks), then up to the 2nd set-up clearance (Q203 + Q204);
- `CYCL DEF 7` datum shift (a translation), `CYCL DEF 19`/`PLANE SPATIAL` with every angle 0 and
  `PLANE RESET` (no tilt), `CYCL DEF 9` (dwell) and `32` (tolerance): no geometry beyond that;
- `LBL n … LBL 0`, `CALL LBL n [REP m]`: local subprograms, expanded (their definition after
  the program's end is not run but where called);
- `TOOL CALL n`: a tool change to T number n (its tool from the request's table or the post's
  tool list); `TOOL CALL "name"` (hyperMILL's, by the tool's name): the T number of hyperMILL's
  `* - T… | … / DM= CR=` comment just before it, else a number of its own (T1, T2… by first
  call, said in a warning); `TOOL DEF`, `BLK FORM`, spindle, coolant and other M codes: no
  geometry.
Refused with their reason: RL/RR, a rotary axis that moves, a tilt other than 0, M128/TCPM, Q
arithmetic (FN 1 and up), other cycles, RND/CHF next to an arc and FK free contours (not read
yet).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field

from service.errors import ParseError, ParseIssue
from service.toolpath.formats.arcs import arc_chords
from service.toolpath.formats.cycles import heidenhain_drilling
from service.toolpath.formats.heidenhain_text import klartext_blocks
from service.toolpath.formats.text import split_lines
from service.toolpath.model import DEFAULT_LIMITS, INCH, Limits, PathBuilder, Toolpath

POLAR_WORD = re.compile(r"(?<![A-Z])(IPA|PA|IPR|PR|IZ|Z)\s*([+-]?(?:\d+\.?\d*|\.\d+))", re.I)  # LP, CP
COORD = re.compile(r"(?<![A-Z])(I?)([XYZABC])\s*([+-]?(?:\d+\.?\d*|\.\d+))", re.I)
HYPERMILL_TOOL = re.compile(r"\s*(?:\d+\s+)?\*\s*-\s*T(\d+)\s*\|")  # `26 * - T626960718 | …`, before its call
FEED = re.compile(r"\bF\s*(MAX\b|AUTO\b|Q(\d+)|([+-]?(?:\d+\.?\d*|\.\d+)))", re.I)
MWORDS = re.compile(r"\bM\s*(\d+)\b", re.I)
QSET = re.compile(r"^FN\s*0\s*:\s*Q(\d+)\s*=\s*([+-]?(?:\d+\.?\d*|\.\d+))", re.I)
CYCLE_PARAM = re.compile(r"Q(\d+)\s*=\s*(?:Q(\d+)|([+-]?(?:\d+\.?\d*|\.\d+)))", re.I)
AXES = "XYZ"
LABEL = re.compile(r"LBL\s+(\d+)\b", re.I)
# the dominant block of CAM output, read without the general machinery: L with X Y Z (or IX IY
# IZ), R0, and F, FMAX or F MAX
FAST = re.compile(r"L((?:\s+I?[XYZ]\s*[+-]?(?:\d+\.?\d*|\.\d+))+)(?:\s+R0)?(?:\s+F\s*(MAX|\d+\.?\d*|\.\d+))?", re.I)


@dataclass
class _Cycle:
    number: int
    q: dict[int, float] = field(default_factory=dict)


class _Reader:
    def __init__(self, units: str | None, chord_tolerance: float, limits: Limits, size: int = 0):
        self.units, self.tol, self.limits = units, chord_tolerance, limits
        self.issues: list[ParseIssue] = []
        self.path = PathBuilder(limits, size)
        self.pos = [0.0, 0.0, 0.0]
        self.known = [False, False, False]
        self.scale: float | None = None
        self.file_units: str | None = None
        self.feed = math.nan
        self.cc: tuple[float, float] | None = None
        self.q: dict[int, float] = {}
        self.cycle: _Cycle | None = None
        self.shift = [0.0, 0.0, 0.0]  # CYCL DEF 7
        self.ended = False
        self.program: str | None = None
        self.lost_at: int | None = None
        self.warnings: list[str] = []
        self.tool_calls: list[tuple[int, int, int]] = []  # TOOL CALL n: (first point, n, line)
        # hyperMILL's tool comment lines (`* - T626960718 | NAME / DM=4.01 CR=0.5`): line, T number
        self.listed: list[tuple[int, int]] = []
        self.named: dict[str, int] = {}  # TOOL CALL "name" without such a comment: its number
        self.labels: dict[int, list[tuple[int, str, int]]] = {}
        self.prev: list[float] | None = None  # where the last contour element began
        self.last_arc: tuple[tuple[float, float], bool] | None = None  # its centre and turn, when an arc
        self.corner: tuple[str, float, int, int] | None = None  # a pending RND/CHF: kind, size, line, column
        self.depth = 0

    def _named_call(self, ln: int, text: str) -> int | None:
        """The T number of `TOOL CALL "name"`: hyperMILL's tool comment since the last call, else
        a number of the name's own (1, 2… by first call), told in a warning; None: no name."""
        m = re.match(r'TOOL\s+CALL\s+"([^"]*)"', text, re.I)
        if m is None:
            return None
        since = self.tool_calls[-1][2] if self.tool_calls else 0
        listed = [t for line, t in self.listed if since < line < ln]
        if listed:
            return listed[-1]
        name = m.group(1)
        if name not in self.named:
            self.named[name] = len(self.named) + 1
            self.warnings.append(
                f'line {ln}: TOOL CALL "{name}" names no T number (no hyperMILL * - T… comment before it): taken '
                f'as T{self.named[name]} (give tools={{"{self.named[name]}": …}}, or tool= for the program\'s only tool)'
            )
        return self.named[name]

    def add_issue(self, ln: int, col: int, code: str, msg: str) -> None:
        self.issues.append(ParseIssue(ln, col, code, msg))
        if len(self.issues) >= self.limits.max_errors:
            raise ParseError(self.issues, "heidenhain")

    # -------------------------------------------------------------------- moves

    def _go(self, ln: int, target: list[float], tknown: list[bool], rapid: bool) -> None:
        was_known = all(self.known)
        if self.corner is not None and was_known and all(tknown):
            self._round_corner(target)
        self.prev, self.last_arc = self.pos, None
        self.pos, self.known = target, tknown
        if not all(tknown):
            return
        brk = not was_known
        if brk and self.lost_at is not None:
            self.warnings.append(
                f"line {ln}: the path resumes here; the moves since line {self.lost_at} go through "
                "machine positions the file does not give (M91, M92)"
            )
            self.lost_at = None
        self.path.add(target[0], target[1], target[2], rapid, self.feed * (self.scale or 1.0), ln, brk)

    def _coords(self, ln: int, text: str, col0: int) -> tuple[list[float], list[bool]] | None:
        target, tknown = list(self.pos), list(self.known)
        scale = self.scale or 1.0
        for m in COORD.finditer(text):
            inc, axis, num = m.group(1).upper(), m.group(2).upper(), float(m.group(3))
            if axis in "ABC":
                if num != 0.0:
                    self.add_issue(
                        ln,
                        col0 + m.start(),
                        "rotary-axis",
                        f"rotary axis {axis} moves to {num:g}: only {axis}+0 is accepted (3-axis milling)",
                    )
                    return None
                continue
            k = AXES.index(axis)
            if inc:
                if not self.known[k]:
                    self.add_issue(ln, col0 + m.start(), "position-unknown", f"I{axis} from an unknown position")
                    return None
                target[k] = self.pos[k] + num * scale
            else:
                target[k], tknown[k] = num * scale + self.shift[k], True
            if abs(target[k]) > self.limits.max_abs_coordinate:
                self.add_issue(ln, col0 + m.start(), "coordinate-range", f"{axis} is out of range")
                return None
        return target, tknown

    def _feed(self, ln: int, text: str, col0: int) -> bool | None:
        """True for a rapid (FMAX applies to its block only); None after an issue."""
        m = FEED.search(text)
        if m is None:
            return False
        if m.group(1).upper() == "MAX":
            return True
        if m.group(1).upper() == "AUTO":
            self.feed = math.nan
            return False
        if m.group(2):
            n = int(m.group(2))
            if n not in self.q:
                self.add_issue(ln, col0 + m.start(), "variable", f"FQ{n}: Q{n} is not set by an FN 0 before it")
                return None
            self.feed = self.q[n]
            return False
        self.feed = float(m.group(3))
        return False

    def _reserve(self, ln: int, col: int, what: str) -> Callable[[int], None]:
        """What an expansion at this block asks before it makes its points (PathBuilder.reserve)."""
        return lambda n: self.path.reserve(n, ln, col, what)

    def _arc(self, ln: int, target: list[float], centre: tuple[float, float], ccw: bool, col: int) -> bool:
        r0 = math.hypot(self.pos[0] - centre[0], self.pos[1] - centre[1])
        r1 = math.hypot(target[0] - centre[0], target[1] - centre[1])
        if r0 < 1e-9 or (abs(r1 - r0) > 0.005 and abs(r1 - r0) > 0.001 * r0):
            self.add_issue(
                ln, col, "arc-radius-mismatch", f"start radius {r0:.6g} mm and end radius {r1:.6g} mm about CC differ"
            )
            return False
        if self.corner is not None:
            kind, _, cl, cc = self.corner
            self.add_issue(cl, cc, "unsupported-block", f"{kind} next to an arc is not read yet (between lines it is)")
            self.corner = None
            return False
        full = math.hypot(target[0] - self.pos[0], target[1] - self.pos[1]) < 1e-9
        room = self._reserve(ln, col, "this arc")
        for p in arc_chords(self.pos, target, centre, (0, 1, 2), ccw, full, self.tol, reserve=room):
            self.path.add(p[0], p[1], p[2], False, self.feed * (self.scale or 1.0), ln)
        self.prev, self.last_arc = self.pos, (centre, ccw)
        self.pos = target
        return True

    def tangent(self) -> tuple[float, float] | None:
        """The XY direction of the last contour element at its end (None after a plunge)."""
        if self.last_arc is not None:
            (cx, cy), ccw = self.last_arc
            rx, ry = self.pos[0] - cx, self.pos[1] - cy
            tx, ty = (-ry, rx) if ccw else (ry, -rx)
        elif self.prev is not None:
            tx, ty = self.pos[0] - self.prev[0], self.pos[1] - self.prev[1]
        else:
            return None
        n = math.hypot(tx, ty)
        return None if n < 1e-12 else (tx / n, ty / n)

    def _round_corner(self, target: list[float]) -> None:
        """RND (an arc of radius R) or CHF (a chamfer of side L) at the corner between the last
        line and the next: the last line shortened, the rounding or chamfer added."""
        assert self.corner is not None
        kind, size, cl, cc = self.corner
        self.corner = None
        t1 = self.tangent() if self.last_arc is None else None
        d2 = [target[k] - self.pos[k] for k in range(3)]
        n2 = math.hypot(d2[0], d2[1])
        if t1 is None or self.prev is None or n2 < 1e-12:
            self.add_issue(
                cl, cc, "unsupported-block", f"{kind} between anything but two lines in the plane is not read yet"
            )
            return
        t2 = (d2[0] / n2, d2[1] / n2)
        cross, dot = t1[0] * t2[1] - t1[1] * t2[0], t1[0] * t2[0] + t1[1] * t2[1]
        turn = math.atan2(cross, dot)
        if abs(turn) < 1e-9:
            return  # no corner: nothing to round
        back = size * math.tan(abs(turn) / 2) if kind == "RND" else size
        n1 = math.hypot(self.pos[0] - self.prev[0], self.pos[1] - self.prev[1])
        if back > n1 + 1e-9 or back > n2 + 1e-9:
            self.add_issue(cl, cc, "corner-size", f"{kind} {size:g} mm does not fit the lines at its corner")
            return
        corner = self.pos
        f1, f2 = back / n1, back / n2
        a = [corner[k] - f1 * (corner[k] - self.prev[k]) for k in range(3)]
        b = [corner[k] + f2 * d2[k] for k in range(3)]
        self.path.x[-1], self.path.y[-1], self.path.z[-1] = a  # the last line now ends where the corner begins
        feed = self.feed * (self.scale or 1.0)
        if kind == "CHF":
            self.path.add(b[0], b[1], b[2], False, feed, cl)
        else:
            side = 1.0 if turn > 0 else -1.0  # the centre on the inside of the turn
            centre = (a[0] - side * size * t1[1], a[1] + side * size * t1[0])
            room = self._reserve(cl, cc, "this RND")
            for p in arc_chords(a, b, centre, (0, 1, 2), turn > 0, False, self.tol, reserve=room):
                self.path.add(p[0], p[1], p[2], False, feed, cl)
        self.pos = b

    # -------------------------------------------------------------------- blocks

    def fast(self, ln: int, text: str) -> bool:
        """The dominant L block when the position is known: True when it was taken here."""
        m = FAST.fullmatch(text)
        if m is None or self.scale is None or self.ended or self.corner is not None or not all(self.known):
            return False
        target = list(self.pos)
        scale = self.scale
        for tok in m.group(1).split():
            inc = tok[0] in "Ii"
            k = "XYZ".index(tok[inc].upper())
            v = float(tok[inc + 1 :]) * scale
            target[k] = target[k] + v if inc else v + self.shift[k]
        f = m.group(2)
        rapid = f is not None and f.upper() == "MAX"
        if f is not None and not rapid:
            self.feed = float(f)
        if max(abs(c) for c in target) > self.limits.max_abs_coordinate:
            return False  # the general path says which
        self.path.add(target[0], target[1], target[2], rapid, self.feed * scale, ln, False)
        self.prev, self.last_arc = self.pos, None
        self.pos = target
        return True

    def block(self, ln: int, text: str, col0: int) -> None:
        head = text.split(None, 1)[0].upper() if text.split() else ""
        rest = text[len(head) :].strip() if head else ""
        up = text.upper()
        if head in ("BEGIN", "END"):
            m = re.match(r"(BEGIN|END)\s+PGM\s+(\S+)\s+(MM|INCH)\s*$", text, re.I)
            if not m:
                self.add_issue(ln, col0, "heidenhain-pgm", f"{head} PGM needs a name and MM or INCH")
                return
            if head == "BEGIN":
                self.program = m.group(2)
                u = "mm" if m.group(3).upper() == "MM" else "inch"
                if self.units is not None and u != self.units:
                    self.add_issue(
                        ln, col0 + m.start(3), "units-conflict", f"the file says {u}, the request says {self.units}"
                    )
                self.file_units, self.scale = u, (INCH if u == "inch" else 1.0)
            else:
                self.ended = True
            return
        if head in ("BLK", "TOOL"):
            if head == "TOOL" and re.search(r"\bTOOL\s+CALL\b.*\b(X|Y)\b\s", up):
                self.add_issue(ln, col0, "tool-axis", "TOOL CALL along X or Y: only a Z tool axis is accepted")
            if re.search(r"\bD[LR]\s*[+-]?0*[1-9]", up):
                self.warnings.append(f"line {ln}: TOOL CALL with DL/DR offsets: the programmed point is still the tip")
            called = re.match(r"TOOL\s+CALL\s+(\d+)\b", up)
            number = int(called.group(1)) if called else self._named_call(ln, text)
            if number is not None and (not self.tool_calls or self.tool_calls[-1][1] != number):
                self.tool_calls.append((len(self.path), number, ln))
            return
        if head == "FN":
            m = QSET.match(text)
            if not m:
                self.add_issue(
                    ln,
                    col0,
                    "variable",
                    "Q parameter arithmetic (FN 1 and up) is not supported: only FN 0 assignments of numbers",
                )
                return
            self.q[int(m.group(1))] = float(m.group(2))
            return
        if head == "LBL" or head == "CALL" or head == "STOP":
            if head == "CALL":
                self._call(ln, text, col0)
            return
        if head == "PLANE":
            if re.match(r"PLANE\s+RESET\b", up) or re.match(
                r"PLANE\s+SPATIAL\s+SPA\s*[+-]?0+(\.0*)?\s+SPB\s*"
                r"[+-]?0+(\.0*)?\s+SPC\s*[+-]?0+(\.0*)?\b",
                up,
            ):
                return
            self.add_issue(ln, col0, "five-axis", "a tilted working plane (PLANE) is not supported: 3-axis only")
            return
        if head == "CYCL":
            self._cycl(ln, text, col0)
            return
        if self.scale is None:
            self.add_issue(ln, col0, "units-missing", "a block before BEGIN PGM … MM|INCH: the units are unknown")
            raise ParseError(self.issues, "heidenhain")
        if head in ("RND", "CHF"):
            m = re.match(r"(RND|CHF)\s*R?\s*([+-]?(?:\d+\.?\d*|\.\d+))", text, re.I)
            if m is None or float(m.group(2)) <= 0 or not all(self.known):
                self.add_issue(ln, col0, "corner-size", f"{head} needs a size > 0 after a known position")
                return
            self.corner = (head, float(m.group(2)) * (self.scale or 1.0), ln, col0)
            return
        if head in ("CTP", "LN", "FL", "FC", "FCT", "FLT", "FPOL", "RPR"):
            self.add_issue(ln, col0, "unsupported-block", f"{head} blocks (free contour programming) are not read yet")
            return
        if re.search(r"\bR[LR]\b", up):
            self.add_issue(
                ln,
                col0 + up.find(" R") + 1,
                "cutter-compensation",
                "radius compensation (RL/RR) is not supported: send the compensated path with R0",
            )
            return
        mcodes = [int(v) for v in MWORDS.findall(text)]
        if 128 in mcodes or "TCPM" in up:
            self.add_issue(ln, col0, "five-axis", "M128/TCPM (tool centre point) is 5-axis: not supported")
            return
        if head == "M" or (head.startswith("M") and head[1:].isdigit()):
            if 99 in mcodes:
                self._cycle_call(ln, col0)
            if 2 in mcodes or 30 in mcodes:
                self.ended = True
            return
        if head in ("L", "LP", "C", "CR", "CP", "CC", "CT"):
            self._motion(ln, head, rest, col0 + len(head) + 1, mcodes)
            return
        self.add_issue(ln, col0, "unsupported-block", f"block {head or text[:20]!r} is not read")

    def _motion(self, ln: int, head: str, rest: str, col0: int, mcodes: list[int]) -> None:
        if self.ended:
            self.add_issue(ln, col0, "after-end", "motion after the end of the program")
            return
        rapid = self._feed(ln, rest, col0)
        if rapid is None:
            return
        if head == "CC":
            t = self._coords(ln, rest, col0)
            if t is not None:
                self.cc = (t[0][0], t[0][1])
            return
        if head in ("LP", "CP"):
            self._polar(ln, head, rest, col0, rapid)
            return
        t = self._coords(ln, rest, col0)
        if t is None:
            return
        target, tknown = t
        if 91 in mcodes or 92 in mcodes:  # machine coordinates
            if all(self.known):
                self.lost_at = ln
            for k, a in enumerate(AXES):
                if re.search(rf"(?<![A-Z]){a}\s*[+-]?[\d.]", rest, re.I):
                    self.known[k] = False
            return
        if head == "L":
            self._go(ln, target, tknown, rapid)
            if 99 in mcodes:
                self._cycle_call(ln, col0)
            return
        if not all(self.known) or not all(tknown):
            self.add_issue(ln, col0, "position-unknown", "an arc from an unknown position")
            return
        if head == "CT":  # tangential arc: tangent to the last element, through the end point
            tan = self.tangent()
            if tan is None:
                self.add_issue(ln, col0, "arc-centre-missing", "CT needs a contour element before it to be tangent to")
                return
            dx, dy = target[0] - self.pos[0], target[1] - self.pos[1]
            dn = -tan[1] * dx + tan[0] * dy  # along the left normal of the tangent
            if abs(dn) < 1e-12:
                self.add_issue(ln, col0, "arc-radius", "CT: the end point lies on the tangent (a line, not an arc)")
                return
            rho = (dx * dx + dy * dy) / (2 * dn)
            self._arc(ln, target, (self.pos[0] - rho * tan[1], self.pos[1] + rho * tan[0]), rho > 0, col0)
            return
        dr = re.search(r"DR\s*([+-])", rest, re.I)
        ccw = dr is not None and dr.group(1) == "+"
        if head == "C":
            if self.cc is None or dr is None:
                self.add_issue(ln, col0, "arc-centre-missing", "C needs a circle centre CC before it and DR+ or DR-")
                return
            self._arc(ln, target, self.cc, ccw, col0)
            return
        m = re.search(r"(?<![A-Z])R\s*([+-]?(?:\d+\.?\d*|\.\d+))", rest, re.I)
        if m is None or dr is None:
            self.add_issue(ln, col0, "arc-radius", "CR needs its radius R± and DR+ or DR-")
            return
        r = float(m.group(1)) * (self.scale or 1.0)
        sx, sy = self.pos[0], self.pos[1]
        dx, dy = target[0] - sx, target[1] - sy
        d = math.hypot(dx, dy)
        h2 = r * r - d * d / 4
        if d < 1e-9 or (h2 < -(0.005**2) and d / 2 - abs(r) > 0.005):
            self.add_issue(ln, col0 + m.start(), "arc-radius", f"CR radius {abs(r):g} mm does not fit the chord")
            return
        h = math.sqrt(max(h2, 0.0))
        # R+: the shorter arc (below 180 deg); the centre left of the chord for a CCW arc
        side = (1 if ccw else -1) * (1 if r > 0 else -1)
        centre = ((sx + target[0]) / 2 - side * h * dy / d, (sy + target[1]) / 2 + side * h * dx / d)
        self._arc(ln, target, centre, ccw, col0)

    def _polar(self, ln: int, head: str, rest: str, col0: int, rapid: bool) -> None:
        if self.cc is None or not all(self.known):
            self.add_issue(ln, col0, "position-unknown", f"{head} needs CC and a known position")
            return
        words = {m.group(1).upper(): float(m.group(2)) for m in POLAR_WORD.finditer(rest)}
        cx, cy = self.cc
        r0 = math.hypot(self.pos[0] - cx, self.pos[1] - cy)
        a0 = math.degrees(math.atan2(self.pos[1] - cy, self.pos[0] - cx))
        scale = self.scale or 1.0
        if head == "LP":
            r = words.get("PR", r0 / scale) * scale + words.get("IPR", 0.0) * scale
            a = words.get("PA", a0) + words.get("IPA", 0.0)
            z = self.pos[2] + words.get("IZ", 0.0) * scale
            if "Z" in words:
                z = words["Z"] * scale + self.shift[2]
            target = [cx + r * math.cos(math.radians(a)), cy + r * math.sin(math.radians(a)), z]
            self._go(ln, target, [True, True, True], rapid)
            return
        if "IPA" not in words or not re.search(r"DR\s*[+-]", rest, re.I):
            self.add_issue(ln, col0, "arc-angle", "CP needs IPA (the angle turned) and DR+ or DR-")
            return
        turn = words["IPA"]
        ccw = turn > 0
        z1 = self.pos[2] + words.get("IZ", 0.0) * scale
        a1 = math.radians(a0 + turn)
        target = [cx + r0 * math.cos(a1), cy + r0 * math.sin(a1), z1]
        full = abs(abs(turn) - 360.0) < 1e-9
        if abs(turn) > 360.0 + 1e-9:
            self.add_issue(ln, col0, "arc-angle", "CP turns more than 360 deg in one block")
            return
        room = self._reserve(ln, col0, "this CP")
        for p in arc_chords(self.pos, target, (cx, cy), (0, 1, 2), ccw, full, self.tol, reserve=room):
            self.path.add(p[0], p[1], p[2], False, self.feed * scale, ln)
        self.pos = target

    # -------------------------------------------------------------------- cycles, labels

    def _cycl(self, ln: int, text: str, col0: int) -> None:
        m = re.match(r"CYCL\s+(DEF|CALL)\s*(\d+)?(?:\s*\.\s*(\d+))?(.*)$", text, re.I)
        if m is None:
            self.add_issue(ln, col0, "canned-cycle", "CYCL needs DEF n or CALL")
            return
        if m.group(1).upper() == "CALL":
            self._cycle_call(ln, col0)
            return
        n, sub, tail = int(m.group(2) or -1), m.group(3), m.group(4)
        if n in (9, 32):
            return  # dwell, tolerance: no geometry
        if n == 7:  # datum shift: 7.1 X, 7.2 Y, 7.3 Z
            for cm in COORD.finditer(tail):
                axis = cm.group(2).upper()
                if axis in AXES and cm.group(1) == "":
                    self.shift[AXES.index(axis)] = float(cm.group(3)) * (self.scale or 1.0)
            return
        if n == 19:
            if sub and int(sub) > 0 and re.search(r"[ABC]\s*[+-]?0*[1-9]", tail, re.I):
                self.add_issue(ln, col0, "five-axis", "CYCL DEF 19 tilts the working plane: 3-axis only")
            return
        if n in (200, 203):
            self.cycle = _Cycle(n)
            for q, ref, num in CYCLE_PARAM.findall(tail):
                if ref:
                    if int(ref) not in self.q:
                        self.add_issue(ln, col0, "variable", f"Q{q}=Q{ref}: Q{ref} is not set by an FN 0")
                        return
                    self.cycle.q[int(q)] = self.q[int(ref)]
                else:
                    self.cycle.q[int(q)] = float(num)
            q = self.cycle.q
            missing = [k for k in (200, 201, 203, 204) if k not in q]
            if missing or q[201] >= 0:
                self.add_issue(ln, col0, "canned-cycle", f"CYCL DEF {n} needs Q200, Q201 < 0, Q203 and Q204")
                self.cycle = None
            elif q.get(202, 1.0) <= 0 or q.get(212, 0.0) < 0 or q.get(205, 0.0) < 0 or q.get(256, 0.2) < 0:
                self.add_issue(ln, col0, "canned-cycle", f"CYCL DEF {n}: Q202 must be > 0, Q205, Q212 and Q256 >= 0")
                self.cycle = None
            elif q.get(213, 0.0) != int(q.get(213, 0.0)) or q.get(213, 0.0) < 0:
                self.add_issue(ln, col0, "canned-cycle", f"CYCL DEF {n}: Q213 (chip breaks) is a whole number >= 0")
                self.cycle = None
            return
        self.add_issue(
            ln,
            col0,
            "canned-cycle",
            f"CYCL DEF {n} is not supported (drilling 200 and 203, datum "
            "shift 7, tilt 19 at 0, dwell 9, tolerance 32 are)",
        )

    def _cycle_call(self, ln: int, col0: int) -> None:
        if self.cycle is None:
            self.add_issue(ln, col0, "canned-cycle", "a cycle call (M99, CYCL CALL) without a CYCL DEF 200/203")
            return
        if not all(self.known):
            self.add_issue(ln, col0, "position-unknown", "a cycle call from an unknown position")
            return
        q = self.cycle.q
        moves = heidenhain_drilling(
            self.cycle.number, q, self.scale or 1.0, self.shift[2],
            self._reserve(ln, col0, f"this call of CYCL DEF {self.cycle.number}"),
        )  # fmt: skip
        x, y = self.pos[0], self.pos[1]
        feed = q.get(206, self.feed)
        keep = self.feed
        self.feed = feed
        for z, rapid in moves:
            self._go(ln, [x, y, z], [True, True, True], rapid)
        self.feed = keep

    def _call(self, ln: int, text: str, col0: int) -> None:
        m = re.match(r"CALL\s+LBL\s+(\d+)(?:\s+REP\s*(\d+))?", text, re.I)
        if m is None:
            self.add_issue(ln, col0, "subprogram", "CALL PGM (another program) is not supported: only CALL LBL")
            return
        n, rep = int(m.group(1)), int(m.group(2) or 0)
        if n not in self.labels:
            self.add_issue(ln, col0, "subprogram", f"CALL LBL {n}: no LBL {n} … LBL 0 in this program")
            return
        if self.depth >= 8:
            self.add_issue(ln, col0, "subprogram", "label calls nested deeper than 8")
            return
        self.depth += 1
        ended, self.ended = self.ended, False
        for _ in range(rep + 1):
            for bl, btext, bcol in self.labels[n]:
                self.block(bl, btext, bcol)
        self.ended = ended
        self.depth -= 1


def read_heidenhain(
    text: str,
    units: str | None = None,
    reference: str = "tip",
    chord_tolerance: float = 0.001,
    limits: Limits = DEFAULT_LIMITS,
) -> Toolpath:
    """Read a Heidenhain conversational program into a Toolpath (mm)."""
    r = _Reader(units, chord_tolerance, limits, len(text))
    lines = split_lines(text, limits, "heidenhain")
    blocks = klartext_blocks(lines)
    if 'TOOL CALL "' in text.upper():  # hyperMILL's tool comments, for its calls by name
        for k, line in enumerate(lines):
            m = HYPERMILL_TOOL.match(line)
            if m:
                r.listed.append((k + 1, int(m.group(1))))
    # local subprograms: LBL n … LBL 0 (a label body is run where it stands too, unless after the end)
    has_labels = any(t[:3].upper() == "LBL" for _, t, _ in blocks)
    if has_labels:
        current: int | None = None
        for ln, btext, bcol in blocks:
            m = LABEL.match(btext)
            if m:
                current = int(m.group(1)) or None
                if current is not None:
                    r.labels[current] = []
            elif current is not None:
                r.labels[current].append((ln, btext, bcol))
    defining = False
    fast = r.fast
    for ln, btext, bcol in blocks:
        if fast(ln, btext):
            continue
        if has_labels:
            m = LABEL.match(btext)
            if m:
                defining = r.ended and int(m.group(1)) != 0
                continue
            if defining:
                continue
        r.block(ln, btext, bcol)
    if r.issues:
        raise ParseError(r.issues, "heidenhain")
    if not blocks or not re.match(r"BEGIN\s+PGM\b", blocks[0][1], re.I):
        raise ParseError(
            [ParseIssue(1, 1, "heidenhain-pgm", "the program does not begin with BEGIN PGM")], "heidenhain"
        )
    if len(r.path) == 0:
        raise ParseError(
            [ParseIssue(max(1, len(blocks)), 1, "no-motion", "the program has no move from a known position")],
            "heidenhain",
        )
    return r.path.build(
        reference=reference,
        source_format="heidenhain",
        source_units=r.file_units or "mm",
        warnings=r.warnings,
        program=r.program,
        tool_calls=r.tool_calls or None,  # resolved by a tool table or the post's tool list
    )
