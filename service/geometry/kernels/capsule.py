"""The ball's swept envelope (paper section 4.1, eq. 3-4), numba kernels: the envelope of a
ball of radius R moving along a segment Cm -> CM of its centres is a capsule. Its lowest point
on the vertical line through (x, y) is, in closed form, the lower root of
(1 - uz^2) t^2 - 2 uz p t + |w|^2 - p^2 - R^2 = 0 (t = z - Cm_z) when the root's foot p + t uz
lies on the segment, else the lowest point of the end spheres, Cz - sqrt(R^2 - d^2). Its
shadow on a row of the grid, and the slow twin of its lowest point.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def capsule_low(x, y, ax, ay, az, bx, by, bz, R):
    """Lowest z of the capsule of radius R around segment A-B on the vertical line (x, y);
    +inf when the line misses it."""
    R2 = R * R
    best = np.inf
    d2 = (x - ax) ** 2 + (y - ay) ** 2
    if d2 <= R2:
        best = az - math.sqrt(R2 - d2)
    d2 = (x - bx) ** 2 + (y - by) ** 2
    if d2 <= R2:
        z = bz - math.sqrt(R2 - d2)
        if z < best:
            best = z
    ux, uy, uz = bx - ax, by - ay, bz - az
    L = math.sqrt(ux * ux + uy * uy + uz * uz)
    if L == 0.0:
        return best
    ux, uy, uz = ux / L, uy / L, uz / L
    a = 1.0 - uz * uz
    if a <= 1e-15:
        return best  # vertical segment: the caps only
    wx, wy = x - ax, y - ay
    p = wx * ux + wy * uy
    b = uz * p
    c = wx * wx + wy * wy - p * p - R2
    disc = b * b - a * c
    if disc < 0.0:
        return best
    t = (b - math.sqrt(disc)) / a
    s = p + t * uz
    if 0.0 <= s <= L:
        z = az + t
        if z < best:
            best = z
    return best


@njit(cache=True)
def shadow_on_row(y, ax, ay, bx, by, R):
    """The x interval where the row y meets the capsule's shadow (the XY segment A-B grown by
    R: two discs and a strip; convex, so one interval), widened by a round-off margin;
    (inf, -inf) when it misses."""
    lo, hi = np.inf, -np.inf
    for cx, cy in ((ax, ay), (bx, by)):
        dy = y - cy
        if dy * dy <= R * R:
            h = math.sqrt(R * R - dy * dy)
            lo, hi = min(lo, cx - h), max(hi, cx + h)
    ux, uy = bx - ax, by - ay
    L = math.sqrt(ux * ux + uy * uy)
    if L > 0.0:
        ux, uy = ux / L, uy / L
        dy = y - ay
        # 0 <= (x - ax) ux + dy uy <= L  and  |(x - ax) uy - dy ux| <= R
        a0, a1 = -np.inf, np.inf
        if abs(ux) > 1e-15:
            t0, t1 = (-dy * uy) / ux, (L - dy * uy) / ux
            a0, a1 = min(t0, t1), max(t0, t1)
        elif not (0.0 <= dy * uy <= L):
            a0, a1 = np.inf, -np.inf
        if abs(uy) > 1e-15:
            t0, t1 = (dy * ux - R) / uy, (dy * ux + R) / uy
            a0, a1 = max(a0, min(t0, t1)), min(a1, max(t0, t1))
        elif abs(dy * ux) > R:
            a0, a1 = np.inf, -np.inf
        if a0 <= a1:
            lo, hi = min(lo, ax + a0), max(hi, ax + a1)
    m = 1e-9 * (1.0 + abs(lo if lo > -np.inf else 0.0) + abs(hi if hi < np.inf else 0.0))
    return lo - m, hi + m


def capsule_low_reference(x: float, y: float, A, B, R: float) -> float:
    """The slow twin of `capsule_low`: the lowest point of the swept sphere, minimised over
    the sphere's position s on the segment. On the part of the segment within R of the line
    (an interval, found by bisection on the distance) the height C(s)_z - sqrt(R^2 - d(s)^2)
    is convex in s, so a golden-section search finds its minimum to round-off. (Plain floats:
    the same IEEE operations as numpy's on the arrays, ten times faster.)"""
    ax, ay, az = (float(v) for v in A)
    bx, by, bz = (float(v) for v in B)
    x, y, R = float(x), float(y), float(R)
    # a line farther than R from the segment's box in XY is farther than R from every centre
    gx = max(min(ax, bx) - x, 0.0, x - max(ax, bx))
    gy = max(min(ay, by) - y, 0.0, y - max(ay, by))
    if gx * gx + gy * gy > R * R:
        return math.inf

    def d2(s):
        return (ax + s * (bx - ax) - x) ** 2 + (ay + s * (by - ay) - y) ** 2

    def height(s):
        return az + s * (bz - az) - math.sqrt(max(0.0, R * R - d2(s)))

    # the parameter of the nearest sphere centre in XY, by ternary search on the convex d2
    lo, hi = 0.0, 1.0
    for _ in range(100):  # (2/3)^100 ~ 2e-18
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        if d2(m1) <= d2(m2):
            hi = m2
        else:
            lo = m1
    s_near = (lo + hi) / 2
    if d2(s_near) > R * R:
        return math.inf

    def edge(inside, outside):
        for _ in range(64):  # 2^-64 ~ 5e-20
            mid = (inside + outside) / 2
            if d2(mid) <= R * R:
                inside = mid
            else:
                outside = mid
        return inside

    s0 = 0.0 if d2(0.0) <= R * R else edge(s_near, 0.0)
    s1 = 1.0 if d2(1.0) <= R * R else edge(s_near, 1.0)
    phi = (math.sqrt(5) - 1) / 2
    lo, hi = s0, s1
    c, d = hi - phi * (hi - lo), lo + phi * (hi - lo)
    for _ in range(90):  # 0.618^90 ~ 1e-19
        if height(c) <= height(d):
            hi = d
        else:
            lo = c
        c, d = hi - phi * (hi - lo), lo + phi * (hi - lo)
    return min(height(s0), height(s1), height((lo + hi) / 2))
