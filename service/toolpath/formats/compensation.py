"""Cutter radius compensation (G41/G42, G40) as LinuxCNC's interpreter computes it, in the G17
plane: the programmed contour is the part's, the tool's centre runs beside it at the radius.

- Each programmed line or arc is offset by the radius to the left (G41) or right (G42) of its
  direction; an arc keeps its centre, its radius grows or shrinks by the tool's.
- At a corner where the tool is outside (convex), an arc of the tool's radius around the
  programmed corner joins the two offsets; where it is inside (concave), both offsets end at
  their intersection (the previous move is shortened: one move is held back until the next is
  known). A corner within TOLERANCE (radians) of tangent gets neither: the next move starts
  where the previous one ended.
- The entry (the first move with compensation on) runs from the uncompensated position to the
  programmed end offset across that move's own direction; an arc entry keeps its centre on the
  radius through its end. The exit (the first move after G40) runs straight from the
  compensated position to the programmed point; an arc there is refused, as LinuxCNC does.
- The control's own errors, with the line: an entry no longer than the radius, an arc the
  tool does not fit inside, a concave corner the tool cannot reach without gouging.

Segments come out in program coordinates (mm) through `emit`; the reader cuts arcs into
chords. Moves along Z only (no XY) are held with the move before them, and follow its end.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

TOLERANCE = 0.05  # rad: a corner this close to tangent is taken as tangent (LinuxCNC's TOLERANCE_CONCAVE_CORNER)
_EQUAL = 1e-9  # mm: two XY positions closer than this are one


@dataclass(frozen=True)
class CompRadii:
    """Where a G41/G42's radius comes from, besides the program's tool comments: D n is tool n
    (its diameter, mm, from the request's tool table, else from the post's tool comments, else
    the request's one tool when the program has one). `mode` "wear": the post already offset
    the path and D holds the wear only (`wear` is the radius then); "control": the radius is
    the tool's plus `wear`; None: as the post's tool comment says (Mastercam's CONTROL COMP or
    WEAR COMP), else control."""

    tools: tuple[tuple[int, float], ...] = ()  # (T number, diameter mm)
    one: float | None = None  # the request's one tool's diameter, mm
    wear: float = 0.0  # mm
    mode: str | None = None  # "control", "wear", or None: as the post's comment says


class CompensationError(Exception):
    """What the control refuses, with the code and message of a ParseIssue."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code, self.message = code, message


@dataclass
class Segment:
    """A compensated move: a line, or an arc about `centre` (XY) in the sense `ccw`."""

    start: list[float]
    end: list[float]
    rapid: bool
    feed: float  # mm/min
    ln: int
    centre: tuple[float, float] | None = None
    ccw: bool = False
    full: bool = False  # a whole turn (its start is its end)
    # the programmed move it is the offset of: its end and its end's direction (unit, XY)
    corner: tuple[float, float] = (0.0, 0.0)
    tangent: tuple[float, float] = (1.0, 0.0)
    radius: float = 0.0  # an arc's offset radius


Emit = Callable[[Segment], None]


def _left(t: tuple[float, float]) -> tuple[float, float]:
    return (-t[1], t[0])


def _unit(dx: float, dy: float) -> tuple[float, float]:
    d = math.hypot(dx, dy)
    return (dx / d, dy / d)


def arc_tangent(centre, p, ccw: bool) -> tuple[float, float]:
    """The direction of travel on an arc about `centre` at point `p` (XY)."""
    ux, uy = _unit(p[0] - centre[0], p[1] - centre[1])
    return (-uy, ux) if ccw else (uy, -ux)


class Compensator:
    """One stretch of compensation: G41/G42 on to the move after G40. `side` is +1 for G41
    (the tool left of the path), -1 for G42; `radius` in mm (0 is allowed: the path as
    programmed, with the same corner rules)."""

    def __init__(self, side: int, radius: float, emit: Emit):
        self.side, self.r, self.emit = side, radius, emit
        self.entered = False
        self.held: Segment | None = None  # the last XY move, its end not yet final
        self.after: list[Segment] = []  # Z-only moves since it, at its end's XY
        self.entry_turn: float | None = None  # the angle between the entry and the move after it
        self._next_ccw = False  # the sense of the arc being joined

    def _offset(self, p, t) -> list[float]:
        n = _left(t)
        s = self.side * self.r
        return [p[0] + s * n[0], p[1] + s * n[1], p[2]]

    def tool_position(self, programmed: list[float]) -> list[float]:
        """Where the tool is: the held move's end, or (before the entry) the programmed point."""
        if self.after:
            return list(self.after[-1].end)
        if self.held is not None:
            return list(self.held.end)
        return list(programmed)

    # ------------------------------------------------------------------------ moves

    def line(self, start, end, rapid: bool, feed: float, ln: int) -> None:
        """A programmed straight move from `start` to `end` (program coordinates, mm)."""
        dx, dy = end[0] - start[0], end[1] - start[1]
        if math.hypot(dx, dy) <= _EQUAL:
            self._z_only(end, rapid, feed, ln)
            return
        t = _unit(dx, dy)
        if not self.entered:
            if math.hypot(dx, dy) <= self.r:
                raise CompensationError(
                    "compensation-entry",
                    f"the compensation's entry move ({math.hypot(dx, dy):.4g} mm) is not longer than the tool "
                    f"radius ({self.r:g} mm)",
                )
            here = self.tool_position(start)
            self.entered = True
            seg = Segment(here, self._offset(end, t), rapid, feed, ln, corner=(end[0], end[1]), tangent=t)
            self._hold(seg)
            return
        s0 = self._join(start, t, ln, feed, None)
        seg = Segment(s0, self._offset(end, t), rapid, feed, ln, corner=(end[0], end[1]), tangent=t)
        self._hold(seg)

    def arc(self, start, end, centre: tuple[float, float], ccw: bool, full: bool, feed: float, ln: int) -> None:
        """A programmed arc (G2/G3) about `centre` (XY), helical when Z changes."""
        r0 = math.hypot(start[0] - centre[0], start[1] - centre[1])
        grows = -1 if ccw else 1  # the left of a counter-clockwise arc is its inside
        r1 = r0 + grows * self.side * self.r
        if r1 <= _EQUAL:
            raise CompensationError(
                "compensation-arc",
                f"the tool (radius {self.r:g} mm) does not fit inside this arc (radius {r0:.4g} mm)",
            )
        t_start, t_end = arc_tangent(centre, start, ccw), arc_tangent(centre, end, ccw)
        e = self._offset(end, t_end)
        if not self.entered:
            # LinuxCNC's arc entry: from where the tool is to the compensated end, the centre moved
            # along the radius through the end so that both are at one distance from it
            here = self.tool_position(start)
            ux, uy = _unit(end[0] - centre[0], end[1] - centre[1])
            # |c + k u - here| = |c + k u - e|: linear in k
            ax, ay = centre[0] - here[0], centre[1] - here[1]
            bx, by = centre[0] - e[0], centre[1] - e[1]
            denom = 2 * ((ax - bx) * ux + (ay - by) * uy)
            if abs(denom) <= _EQUAL:
                raise CompensationError("compensation-entry", "the compensation's entry arc has no centre")
            k = -((ax * ax + ay * ay) - (bx * bx + by * by)) / denom
            c = (centre[0] + k * ux, centre[1] + k * uy)
            self.entered = True
            seg = Segment(here, e, False, feed, ln, centre=c, ccw=ccw, corner=(end[0], end[1]), tangent=t_end,
                          radius=math.hypot(e[0] - c[0], e[1] - c[1]))  # fmt: skip
            self._hold(seg)
            return
        self._next_ccw = ccw
        s0 = self._join(start, t_start, ln, feed, (centre, r1))
        seg = Segment(s0, e, False, feed, ln, centre=centre, ccw=ccw, full=full, corner=(end[0], end[1]),
                      tangent=t_end, radius=r1)  # fmt: skip
        self._hold(seg)

    def exit_line(self, end, rapid: bool, feed: float, ln: int) -> None:
        """The first move after G40: straight from the compensated position to `end`."""
        here = self.tool_position(end)
        self.flush()
        self.emit(Segment(here, list(end), rapid, feed, ln))

    def flush(self) -> None:
        """Every held move out as it stands (compensation ends, or the program does)."""
        if self.held is not None:
            self.emit(self.held)
        for seg in self.after:
            self.emit(seg)
        self.held, self.after = None, []

    # ------------------------------------------------------------------------ corners

    def _z_only(self, end, rapid: bool, feed: float, ln: int) -> None:
        here = self.tool_position(end)
        seg = Segment(here, [here[0], here[1], end[2]], rapid, feed, ln)
        if self.held is None:
            self.emit(seg)
        else:
            self.after.append(seg)

    def _hold(self, seg: Segment) -> None:
        self.flush()
        self.held = seg

    def _join(self, corner, t2: tuple[float, float], ln: int, feed: float,
              circle: tuple[tuple[float, float], float] | None) -> list[float]:  # fmt: skip
        """The corner between the held move and the next (starting at `corner` in direction
        t2; `circle`: its offset circle when it is an arc): the held move ended or cut short, a
        corner arc made; the next move's start."""
        held = self.held
        if held is None:  # nothing held (a Z-only stretch after the entry was flushed): as tangent
            return self.tool_position(corner)
        t1 = held.tangent
        turn = math.atan2(t1[0] * t2[1] - t1[1] * t2[0], t1[0] * t2[0] + t1[1] * t2[1])
        if self.entry_turn is None:
            self.entry_turn = turn
        c = [corner[0], corner[1], self.tool_position(corner)[2]]  # after any Z-only moves held
        inward = self.side * turn  # > 0: the path turns towards the tool (concave)
        if abs(turn) > math.pi - TOLERANCE:
            # going back: concave where an arc (either move) curves away from the tool, as LinuxCNC
            away = [not a.ccw if self.side > 0 else a.ccw for a in (held,) if a.centre is not None]
            if circle is not None:
                away.append(not self._next_ccw if self.side > 0 else self._next_ccw)
            inward = math.pi if any(away) else -math.pi
        if inward > TOLERANCE:
            p = self._intersection(held, c, t2, circle)
            self._end_held_at(p)
            start = list(p)
            self.flush()
            return start
        start = self._offset(c, t2)
        if inward < -TOLERANCE and self.r > 0:
            self.flush()
            self.emit(Segment(list(held.end), start, held.rapid, feed, ln, centre=(c[0], c[1]), ccw=self.side < 0,
                              radius=self.r))  # fmt: skip
            return start
        here = self.tool_position(c)
        self.flush()
        return here

    def _end_held_at(self, p: list[float]) -> None:
        held = self.held
        assert held is not None
        held.end = [p[0], p[1], held.end[2]]
        held.full = False
        for seg in self.after:
            seg.start[:2] = p[:2]
            seg.end[:2] = p[:2]

    def _intersection(self, held: Segment, corner, t2, circle) -> list[float]:
        """Where the held move's offset meets the next move's (its offset line, or its offset
        circle when it is an arc): the one nearest the corner, which must lie on the held move."""
        s = self.side * self.r
        n2 = _left(t2)
        b0 = (corner[0] + s * n2[0], corner[1] + s * n2[1])
        if circle is not None:
            cands = _meet_circle(held, circle)
        elif held.centre is None:
            cands = _lines(held.end, held.tangent, b0, t2)  # the offset line, wherever the move began
        else:
            cands = _line_circle(b0, t2, held.centre, held.radius)
        # the corner shortens the held move: of the points on it, the one nearest its end
        on = [(back, q) for q in cands if _on(held, q) and (back := _back(held, q)) >= -_EQUAL]
        if not on:
            raise _gouge()
        p = min(on)[1]
        return [p[0], p[1], corner[2]]


def _gouge() -> CompensationError:
    return CompensationError(
        "compensation-gouge", "the tool cannot reach this concave corner without gouging the move before it"
    )


def _lines(a0, ta, b0, tb) -> list[tuple[float, float]]:
    den = ta[0] * tb[1] - ta[1] * tb[0]
    if abs(den) < 1e-15:
        return []
    k = ((b0[0] - a0[0]) * tb[1] - (b0[1] - a0[1]) * tb[0]) / den
    return [(a0[0] + k * ta[0], a0[1] + k * ta[1])]


def _line_circle(p0, t, c, r) -> list[tuple[float, float]]:
    fx, fy = p0[0] - c[0], p0[1] - c[1]
    b = fx * t[0] + fy * t[1]
    disc = b * b - (fx * fx + fy * fy - r * r)
    if disc < 0:
        return []
    q = math.sqrt(disc)
    return [(p0[0] + k * t[0], p0[1] + k * t[1]) for k in (-b - q, -b + q)]


def _circles(c0, r0, c1, r1) -> list[tuple[float, float]]:
    dx, dy = c1[0] - c0[0], c1[1] - c0[1]
    d = math.hypot(dx, dy)
    if d <= _EQUAL or d > r0 + r1 or d < abs(r0 - r1):
        return []
    a = (r0 * r0 - r1 * r1 + d * d) / (2 * d)
    h = math.sqrt(max(r0 * r0 - a * a, 0.0))
    mx, my = c0[0] + a * dx / d, c0[1] + a * dy / d
    return [(mx - h * dy / d, my + h * dx / d), (mx + h * dy / d, my - h * dx / d)]


def _meet_circle(held: Segment, circle) -> list[tuple[float, float]]:
    c, r = circle
    if held.centre is None:
        return _line_circle(held.end, held.tangent, c, r)
    return _circles(held.centre, held.radius, c, r)


def _back(seg: Segment, p) -> float:
    """How far back from the segment's end p lies (along a line, or in angle on an arc)."""
    if seg.centre is None:
        return -((p[0] - seg.end[0]) * seg.tangent[0] + (p[1] - seg.end[1]) * seg.tangent[1])
    c = seg.centre
    a1 = math.atan2(seg.end[1] - c[1], seg.end[0] - c[0])
    ap = math.atan2(p[1] - c[1], p[0] - c[0])
    back = ((a1 - ap) if seg.ccw else (ap - a1)) % (2 * math.pi)
    return back if back < 2 * math.pi - 1e-9 else 0.0


def _on(seg: Segment, p) -> bool:
    """p lies on the segment after its start (a line: along the programmed direction; an arc:
    within its sweep), within a nanometre's slack."""
    if seg.centre is None:  # ahead of its start in the programmed direction
        return (p[0] - seg.start[0]) * seg.tangent[0] + (p[1] - seg.start[1]) * seg.tangent[1] >= -_EQUAL
    c = seg.centre
    a0 = math.atan2(seg.start[1] - c[1], seg.start[0] - c[0])
    a1 = math.atan2(seg.end[1] - c[1], seg.end[0] - c[0])
    ap = math.atan2(p[1] - c[1], p[0] - c[0])
    sign = 1 if seg.ccw else -1
    sweep = (sign * (a1 - a0)) % (2 * math.pi) or (2 * math.pi if seg.full else 0.0)
    at = (sign * (ap - a0)) % (2 * math.pi)
    return at <= sweep + 1e-12 or at >= 2 * math.pi - 1e-9
