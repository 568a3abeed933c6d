"""Along a probe's line P + t n, where it is inside what a move removed (any cutter swept along
a segment, and what stands above it): the intervals e_s of the CMM's simulated deviation
comes from (service.cmm.simulated), numba kernels."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cad.kinds import T_REACH
from service.geometry.kernels.cutters import tool_low


@njit(cache=True)
def _line_in_shadow(px, py, ux, uy, ax, ay, bx, by, R, reach):
    """[t0, t1] within [-reach, reach] where (px, py) + t (ux, uy) lies within R of the XY
    segment A-B (its shadow: two discs and a strip, convex, so one interval); t0 > t1 when the
    line misses it. A vertical line (u = 0): all of it, or nothing."""
    u2 = ux * ux + uy * uy
    if u2 <= 1e-24:
        wx, wy = px - ax, py - ay
        dx, dy = bx - ax, by - ay
        D = dx * dx + dy * dy
        s = 0.0 if D <= 1e-300 else min(1.0, max(0.0, (wx * dx + wy * dy) / D))
        d2 = (wx - s * dx) ** 2 + (wy - s * dy) ** 2
        return (-reach, reach) if d2 <= R * R else (1.0, 0.0)
    lo, hi = np.inf, -np.inf
    for cx, cy in ((ax, ay), (bx, by)):  # |p + t u - c| <= R
        wx, wy = px - cx, py - cy
        pb = wx * ux + wy * uy
        disc = pb * pb - u2 * (wx * wx + wy * wy - R * R)
        if disc >= 0.0:
            sq = math.sqrt(disc)
            lo, hi = min(lo, (-pb - sq) / u2), max(hi, (-pb + sq) / u2)
    dx, dy = bx - ax, by - ay
    L = math.sqrt(dx * dx + dy * dy)
    if L > 0.0:  # the strip: 0 <= (x - A).e <= L and |(x - A) x e| <= R, e = (B - A) / L
        ex, ey = dx / L, dy / L
        wx, wy = px - ax, py - ay
        t0, t1 = -np.inf, np.inf
        for c0, c1, w, v in ((0.0, L, wx * ex + wy * ey, ux * ex + uy * ey),
                             (-R, R, wx * ey - wy * ex, ux * ey - uy * ex)):  # fmt: skip
            if abs(v) <= 1e-300:
                if not (c0 <= w <= c1):
                    t0, t1 = np.inf, -np.inf
            else:
                s0, s1 = (c0 - w) / v, (c1 - w) / v
                t0, t1 = max(t0, min(s0, s1)), min(t1, max(s0, s1))
        if t0 <= t1:
            lo, hi = min(lo, t0), max(hi, t1)
    return max(lo, -reach), min(hi, reach)


@njit(cache=True)
def _over(t, g, tool):
    """φ(t) of line_intervals on the line and move g = (P, n, A, B): the line's height over
    the swept tool's lower surface (-inf off its shadow, where round-off puts the line at the
    rim)."""
    x, y = g[0] + t * g[3], g[1] + t * g[4]
    return g[2] + t * g[5] - tool_low(x, y, g[6], g[7], g[8], g[9], g[10], g[11], tool)


@njit(cache=True)
def _edge(inside, outside, g, tool):
    """Where φ falls below 0 between `inside` (φ ≥ 0) and `outside`, by bisection to round-off
    (φ concave: one crossing); `outside` itself when φ is not below 0 there."""
    if _over(outside, g, tool) >= 0.0:
        return outside
    for _ in range(200):
        mid = 0.5 * (inside + outside)
        if mid == inside or mid == outside:
            break
        if _over(mid, g, tool) >= 0.0:
            inside = mid
        else:
            outside = mid
    return inside


@njit(parallel=True, cache=True)
def line_intervals(P, n, q, seg, a, b, tool_of, tools, reach):
    """For each pair k of a line P[q[k]] + t n[q[k]] and a segment seg[k] of tips a → b cut by
    tool tools[tool_of[seg[k]]]: the interval [lo, hi] of t in [-2 reach, 2 reach] where the line
    is in what that move removes — on or above the swept tool's lower surface, the tool and
    the shank over it (lo > hi: nowhere). That set is convex (the region over a convex lower
    envelope: tool_low is convex in (x, y) on the shadow), so along the line
    φ(t) = z(t) - tool_low(x(t), y(t)) is concave on the interval where the line is over the
    shadow: its maximum by golden section, then each end of {φ ≥ 0} by bisection, each a sure
    search on a concave function, to round-off."""
    m = len(q)
    lo = np.full(m, 1.0)
    hi = np.full(m, -1.0)
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    for k in prange(m):
        i, j = q[k], seg[k]
        tool = tools[tool_of[j]]
        g = (P[i, 0], P[i, 1], P[i, 2], n[i, 0], n[i, 1], n[i, 2], a[j, 0], a[j, 1], a[j, 2], b[j, 0], b[j, 1], b[j, 2])
        # searched over twice the reach: an end found at its bound is past the reach, and
        # e_s then says so (±inf), as the capsules' closed form does
        d0, d1 = _line_in_shadow(g[0], g[1], g[3], g[4], g[6], g[7], g[9], g[10], tool[T_REACH], 2.0 * reach)
        if d0 > d1:
            continue
        x0, x1 = d0, d1
        c, d = x1 - golden * (x1 - x0), x0 + golden * (x1 - x0)
        fc, fd = _over(c, g, tool), _over(d, g, tool)
        for _ in range(120):  # 0.618^120 ~ 1e-25 of the interval
            if x1 - x0 <= 1e-15 * (1.0 + abs(x0)):
                break
            if fc >= fd:
                x1, d, fd = d, c, fc
                c = x1 - golden * (x1 - x0)
                fc = _over(c, g, tool)
            else:
                x0, c, fc = c, d, fd
                d = x0 + golden * (x1 - x0)
                fd = _over(d, g, tool)
        top, best = (c, fc) if fc >= fd else (d, fd)
        for t_end in (d0, d1):  # concave: the maximum may be at an end
            f_end = _over(t_end, g, tool)
            if f_end > best:
                top, best = t_end, f_end
        if best >= 0.0:
            lo[k], hi[k] = _edge(top, d0, g, tool), _edge(top, d1, g, tool)
    return lo, hi
