"""Arcs cut into chords within a tolerance: shared by the G-code (G2/G3) and APT (CIRCLE)
readers; and a G-code arc's centre from its words (I J K or R), with what is wrong with them."""

from __future__ import annotations

import math
from collections.abc import Callable

MIN_CHORD_TOLERANCE = 1e-6  # mm (a nanometre): below it no machine moves, and the chords divide by it
Reserve = Callable[[int], None]  # asked for the points an expansion will make, before it makes them


def chord_step(r: float, tol: float) -> float:
    """The angle of a chord of a circle of radius r that stays within tol of it (tol floored
    at MIN_CHORD_TOLERANCE)."""
    tol = max(tol, MIN_CHORD_TOLERANCE)
    return 2 * math.acos(1 - tol / r) if r > tol else math.pi


def arc_chords(start, end, centre, axes, ccw: bool, full: bool, tol: float, turns: int = 0,
               reserve: Reserve | None = None):  # fmt: skip
    """Chord end points of a (possibly helical) arc, `end` last; radius blends linearly.

    start, end : (3,) mm; centre : (2,) in the plane's axes; axes : (first, second, normal)
    indices into (x, y, z); ccw : counter-clockwise seen from the normal axis; full : a whole
    turn (start == end); tol : chordal tolerance, mm; turns : full turns before the arc
    (Sinumerik's TURN=), the motion along the normal spread over them and the arc alike;
    reserve : told the number of chords before any is made (it raises when there is no room)."""
    a, b, nrm = axes
    sa, sb = start[a] - centre[0], start[b] - centre[1]
    ea, eb = end[a] - centre[0], end[b] - centre[1]
    r0, r1 = math.hypot(sa, sb), math.hypot(ea, eb)
    t0, t1 = math.atan2(sb, sa), math.atan2(eb, ea)
    sweep = t1 - t0
    if ccw:
        if sweep <= 0:
            sweep += 2 * math.pi
    elif sweep >= 0:
        sweep -= 2 * math.pi
    if full:
        sweep = 2 * math.pi if ccw else -2 * math.pi
    sweep += turns * (2 * math.pi if ccw else -2 * math.pi)
    n = max(1, math.ceil(abs(sweep) / chord_step(max(r0, r1), tol) - 1e-12))
    if reserve is not None:
        reserve(n)
    out = []
    for k in range(1, n):
        f = k / n
        t = t0 + sweep * f
        rr = r0 + (r1 - r0) * f
        p = [0.0, 0.0, 0.0]
        p[a] = centre[0] + rr * math.cos(t)
        p[b] = centre[1] + rr * math.sin(t)
        p[nrm] = start[nrm] + (end[nrm] - start[nrm]) * f
        out.append(p)
    out.append(list(end))
    return out


def _differ(r0: float, r1: float) -> bool:
    return abs(r1 - r0) > 0.005 and abs(r1 - r0) > 0.001 * r0


def _fits(start, end, centre, a: int, b: int) -> bool:
    r0 = math.hypot(start[a] - centre[0], start[b] - centre[1])
    r1 = math.hypot(end[a] - centre[0], end[b] - centre[1])
    return r0 > 1e-9 and not _differ(r0, r1)


# plane (G17/G18/G19 in tenths) -> (first axis, second axis, normal axis) into (x, y, z); right-handed
PLANES = {170: (0, 1, 2), 180: (2, 0, 1), 190: (1, 2, 0)}
OFFSET_LETTER = {0: "I", 1: "J", 2: "K"}


def arc_points(
    words: dict[str, float],
    start: list[float],
    end: list[float],
    plane: int,
    ccw: bool,
    arc_absolute: bool,
    scale: float,
    tol: float,
    turns: int = 0,
    reserve: Reserve | None = None,
    from_end: bool = False,
) -> tuple[list[list[float]] | None, tuple[str, str, str] | None]:
    """The chord points of a G2/G3 block (words in file units, start and end in mm; `turns` full
    turns first; `reserve` told their number first), or None and the problem: (code, the letters
    it is about, message)."""
    centre, full, problem = arc_centre(words, start, end, plane, ccw, arc_absolute, scale, from_end)
    if centre is None:
        return None, problem
    return arc_chords(start, end, centre, PLANES[plane], ccw, bool(full), tol, turns, reserve), None


Problem = tuple[str, str, str]  # (code, the letters it is about, message)


def arc_centre(
    words: dict[str, float], start: list[float], end: list[float], plane: int, ccw: bool, arc_absolute: bool,
    scale: float, from_end: bool = False,
) -> tuple[tuple[float, float], bool, None] | tuple[None, None, Problem]:  # fmt: skip
    """A G2/G3 block's centre in the plane's axes and whether it is a whole turn, or the problem.
    `from_end`: I J K are offsets from the arc's end (posts for controls that measure them so)."""
    axes = PLANES[plane]
    a, bb, _ = axes
    name = {170: "G17", 180: "G18", 190: "G19"}[plane]
    allowed = {OFFSET_LETTER[a], OFFSET_LETTER[bb]}
    # an offset along the plane's normal is refused unless it is 0 (FreeCAD writes K0 on G17)
    wrong = [k for k in "IJK" if k in words and k not in allowed and words[k] != 0.0]
    if wrong:
        return None, None, ("arc-plane", wrong[0], f"{wrong[0]} is not an offset of the {name} plane")
    has_r = "R" in words
    has_ijk = any(k in words for k in allowed)
    if has_r and has_ijk:
        return None, None, ("arc-r-and-ijk", "R", "an arc takes either R or I J K, not both")
    if not has_r and not has_ijk:
        return None, None, ("arc-centre-missing", "XYZ", "arc without I J K or R")
    same = math.hypot(end[a] - start[a], end[bb] - start[bb]) < 1e-9
    if has_r:
        r = words["R"] * scale
        if same:
            return None, None, ("arc-full-circle-r", "R", "a full circle cannot be given by R: use I J K")
        if abs(r) < 1e-9:
            return None, None, ("arc-radius", "R", "arc radius R is zero")
        ma, mb = (start[a] + end[a]) / 2, (start[bb] + end[bb]) / 2
        da, db = end[a] - start[a], end[bb] - start[bb]
        d = math.hypot(da, db)
        h2 = r * r - d * d / 4
        if h2 < -(0.005**2) and d / 2 - abs(r) > 0.005:
            return None, None, ("arc-radius", "R", f"R = {abs(r):g} mm is smaller than half the chord ({d / 2:g} mm)")
        h = math.sqrt(max(h2, 0.0))
        # left of the chord for a counter-clockwise arc under 180 deg; R < 0 takes the other side
        side = (1 if ccw else -1) * (1 if r > 0 else -1)
        return (ma - side * h * db / d, mb + side * h * da / d), False, None
    oa = words.get(OFFSET_LETTER[a], 0.0) * scale
    ob = words.get(OFFSET_LETTER[bb], 0.0) * scale
    base = end if from_end else start
    centre = (oa, ob) if arc_absolute else (base[a] + oa, base[bb] + ob)
    r0 = math.hypot(start[a] - centre[0], start[bb] - centre[1])
    r1 = math.hypot(end[a] - centre[0], end[bb] - centre[1])
    if r0 < 1e-9:
        return None, None, ("arc-radius", "IJK", "arc centre at its start point (radius zero)")
    if _differ(r0, r1):
        # say what the post must have meant, when another reading of I J K fits
        other = (start[a] + oa, start[bb] + ob) if from_end else (end[a] + oa, end[bb] + ob)
        if not arc_absolute and _fits(start, end, (oa, ob), a, bb):
            hint = ": the offsets fit as an absolute centre (the program needs G90.1, or give ijk=absolute)"
        elif not arc_absolute and _fits(start, end, other, a, bb) and not from_end:
            hint = (": I J K fit as offsets from the end point, where this post measures them (RS274 measures "
                    "from the start): give ijk=end")  # fmt: skip
        elif not arc_absolute and _fits(start, end, other, a, bb):
            hint = ": I J K fit as offsets from the start point, as RS274 measures them: leave out ijk=end"
        else:
            hint = ""
        return (
            None,
            None,
            (
                "arc-radius-mismatch",
                "IJK",
                f"start radius {r0:.6g} mm and end radius {r1:.6g} mm differ by {abs(r1 - r0):.4g} mm{hint}",
            ),
        )
    return centre, same, None


def circle_through(p0, p1, p2, tol: float, reserve: Reserve | None = None) -> list[list[float]] | None:
    """Chord end points (p2 last) of the arc from p0 through p1 to p2, in whatever plane the
    three points span (Sinumerik's CIP); None when they are collinear. `reserve`: as arc_chords."""
    a = [p1[k] - p0[k] for k in range(3)]
    b = [p2[k] - p0[k] for k in range(3)]
    n = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    nn = sum(c * c for c in n)
    if nn < 1e-18 * max(1.0, sum(c * c for c in a) * sum(c * c for c in b)):
        return None
    aa, bb = sum(c * c for c in a), sum(c * c for c in b)
    # the centre: p0 + (|a|^2 (b x n) + |b|^2 (n x a)) / (2 |n|^2)
    bxn = [b[1] * n[2] - b[2] * n[1], b[2] * n[0] - b[0] * n[2], b[0] * n[1] - b[1] * n[0]]
    nxa = [n[1] * a[2] - n[2] * a[1], n[2] * a[0] - n[0] * a[2], n[0] * a[1] - n[1] * a[0]]
    c = [p0[k] + (aa * bxn[k] + bb * nxa[k]) / (2 * nn) for k in range(3)]
    r = math.dist(c, p0)
    u = [(p0[k] - c[k]) / r for k in range(3)]
    ln = math.sqrt(nn)
    w = [n[k] / ln for k in range(3)]
    v = [w[1] * u[2] - w[2] * u[1], w[2] * u[0] - w[0] * u[2], w[0] * u[1] - w[1] * u[0]]

    def angle(p):
        d = [p[k] - c[k] for k in range(3)]
        return math.atan2(sum(d[k] * v[k] for k in range(3)), sum(d[k] * u[k] for k in range(3))) % (2 * math.pi)

    sweep = angle(p2) or 2 * math.pi  # n = a x b orients the turn from p0 through p1 to p2 positively
    k = max(1, math.ceil(sweep / chord_step(r, tol) - 1e-12))
    if reserve is not None:
        reserve(k)
    out = []
    for i in range(1, k):
        t = sweep * i / k
        out.append([c[j] + r * (math.cos(t) * u[j] + math.sin(t) * v[j]) for j in range(3)])
    out.append(list(p2))
    return out
