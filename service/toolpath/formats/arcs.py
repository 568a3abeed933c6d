"""Arcs cut into chords within a tolerance: shared by the G-code (G2/G3) and APT (CIRCLE)
readers."""

from __future__ import annotations

import math


def arc_chords(start, end, centre, axes, ccw: bool, full: bool, tol: float):
    """Chord end points of a (possibly helical) arc, `end` last; radius blends linearly.

    start, end : (3,) mm; centre : (2,) in the plane's axes; axes : (first, second, normal)
    indices into (x, y, z); ccw : counter-clockwise seen from the normal axis; full : a whole
    turn (start == end); tol : chordal tolerance, mm."""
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
    r = max(r0, r1)
    step = 2 * math.acos(1 - tol / r) if r > tol else math.pi
    n = max(1, math.ceil(abs(sweep) / step - 1e-12))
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
