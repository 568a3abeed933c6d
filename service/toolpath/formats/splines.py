"""B-spline CL curves (NX CLSF `NURBS/`, `KNOT/`, `CNTRL/`) cut into chords within a tolerance.

NX writes a clamped, non-rational curve whose first control point is the tool's position (the
GOTO before the NURBS record), then CNTRL records for the others; KNOT lists the knot vector
without its leading zeros and with its end value once, so the degree follows from the counts:
(control points) - (interior knots) - 1, cubic in every file seen.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from service.toolpath.formats.arcs import MIN_CHORD_TOLERANCE

MIN_SPANS = 8  # samples per knot span before refinement: a span's chord test then sees its bends
MAX_DEPTH = 20  # halvings of a sample interval at most


def clamped_knots(listed: list[float], n_ctrl: int) -> tuple[list[float], int]:
    """The full knot vector and the degree from NX's listing; ValueError with the reason."""
    if len(listed) < 1:
        raise ValueError("no KNOT values")
    interior, end = listed[:-1], listed[-1]
    degree = n_ctrl - len(interior) - 1
    if not 1 <= degree <= 7:
        raise ValueError(f"{n_ctrl} control points and {len(listed)} knots give no B-spline of degree 1 to 7")
    knots = [0.0] * (degree + 1) + interior + [end] * (degree + 1)
    if any(b < a for a, b in zip(knots, knots[1:], strict=False)) or end <= 0:
        raise ValueError("the knots do not increase")
    return knots, degree


def curve_point(t: float, ctrl: list[list[float]], knots: list[float], p: int) -> list[float]:
    """de Boor's algorithm at t."""
    n = len(ctrl) - 1
    k = p
    while k < n and t >= knots[k + 1]:
        k += 1
    d = [list(ctrl[j + k - p]) for j in range(p + 1)]
    for r in range(1, p + 1):
        for j in range(p, r - 1, -1):
            i = j + k - p
            den = knots[i + p - r + 1] - knots[i]
            a = 0.0 if den == 0 else (t - knots[i]) / den
            d[j] = [(1 - a) * d[j - 1][c] + a * d[j][c] for c in range(3)]
    return d[p]


def spline_chords(ctrl: list[list[float]], knots: list[float], degree: int, tol: float,
                  reserve: Callable[[int], None] | None = None) -> list[list[float]]:  # fmt: skip
    """Points along the curve (the first control point excluded, the last included) whose chords
    stay within `tol` (floored at MIN_CHORD_TOLERANCE) of the curve at their mid-parameters, each
    knot span sampled MIN_SPANS times first; `reserve` told of them as they come, a thousand at a
    time (it raises when there is no room)."""
    tol = max(tol, MIN_CHORD_TOLERANCE)
    t0, t1 = knots[degree], knots[-degree - 1]
    ts = sorted({t0, t1, *(k for k in knots if t0 < k < t1)})
    base = [a + (b - a) * i / MIN_SPANS for a, b in zip(ts, ts[1:], strict=False) for i in range(MIN_SPANS)] + [t1]
    out: list[list[float]] = []
    prev_t, prev_p = base[0], curve_point(base[0], ctrl, knots, degree)
    for t in base[1:]:
        stack = [(prev_t, prev_p, t, curve_point(t, ctrl, knots, degree) if t < t1 else list(ctrl[-1]), 0)]
        while stack:
            a, pa, b, pb, depth = stack.pop()
            m = 0.5 * (a + b)
            pm = curve_point(m, ctrl, knots, degree)
            chord_mid = [(pa[c] + pb[c]) / 2 for c in range(3)]
            if depth < MAX_DEPTH and math.dist(pm, chord_mid) > tol:
                stack.append((m, pm, b, pb, depth + 1))
                stack.append((a, pa, m, pm, depth + 1))
                continue
            out.append(pb)
            if reserve is not None and len(out) % 1000 == 0:
                reserve(len(out))
        prev_t, prev_p = t, out[-1]
    if reserve is not None:
        reserve(len(out))
    return out
