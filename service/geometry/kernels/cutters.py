"""The cutters of service.toolpath.cutters (ball, flat, bull-nose, tapered ball, drill) swept
along a move, numba kernels: the lowest point, over a vertical line, of the tool swept along a
segment of tip positions A → B (its axis vertical), and its profile — what the Z-buffer
(kernels.zbuffer), the CMM's lines (kernels.probe_lines) and the cusps (kernels.cusps) take.

Over the vertical line through q, the swept tool is lowest at min over t in [0, 1] of

    f(t) = A_z + t (B_z − A_z) + h(ρ(t)),   ρ(t) = |q − A_xy − t (B − A)_xy|

with h the tool's profile (convex, nondecreasing) where ρ(t) ≤ ρ_max. Each tool is the union
of primitives whose minimum is found exactly:

- flat disc of radius r0 at the tip (flat: r0 = R; bull: r0 = R − r): f is linear on the
  interval where ρ ≤ r0 (a quadratic's roots), so its minimum is at an end — closed form;
- ball (ball: radius R; tapered: the tip ball, radius rt): the capsule of kernels.capsule —
  closed form. On a tapered tool the ball is taken whole: past ρ_t it lies above the cone
  tangent to it, so it never undercuts the true tool and the minimum is unchanged;
- cone (tapered: from ρ_t to ρ_max, slope k = 1/tan α): f = linear + k ρ(t) is convex, and
  its stationary point solves a quadratic — closed form, clipped to the band's intervals;
- torus (bull: the corner, tube r around the circle of radius r0, r above the tip): on each
  interval of t where r0 ≤ ρ ≤ R (at most two), f is convex — g(ρ) = r − √(r² − (ρ − r0)²)
  is convex and nondecreasing there and ρ(t) is convex — so f' is nondecreasing and its
  sign change is found by Newton steps inside a bracket that bisection shrinks whenever a
  step leaves it or stalls (rtsafe): the root is never lost and the bracket always shrinks,
  so convergence is guaranteed, not hoped for (to 2⁻⁵² of the segment). A primitive is
  skipped when its lower bound cannot beat the point's current height.

`tool_low_reference` is the slow twin: a golden-section search on the whole profile h(ρ)
(convex over the one interval where ρ ≤ ρ_max), written from the tool model, not from the
primitives.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cad.kinds import BALL, BULL, CENTRED_BALL, FLAT, T_CORNER, T_FLAT, T_H_T, T_R, T_REACH, T_RHO_T, T_SHAPE, T_SLOPE
from service.geometry.kernels.capsule import capsule_low


@njit(cache=True)
def _interval(wx, wy, dx, dy, rad):
    """[t0, t1] within [0, 1] where |w − t d| ≤ rad in XY; t0 > t1 when empty."""
    D = dx * dx + dy * dy
    W = wx * wx + wy * wy
    r2 = rad * rad
    if D <= 1e-300:
        return (0.0, 1.0) if W <= r2 else (1.0, 0.0)
    p = wx * dx + wy * dy
    disc = p * p - D * (W - r2)
    if disc < 0.0:
        return 1.0, 0.0
    s = math.sqrt(disc)
    return max(0.0, (p - s) / D), min(1.0, (p + s) / D)


@njit(cache=True)
def _pieces(wx, wy, dx, dy, r_in, r_out):
    """The (at most two) intervals of t in [0, 1] where r_in ≤ ρ(t) ≤ r_out."""
    o0, o1 = _interval(wx, wy, dx, dy, r_out)
    if o0 > o1:
        return 1.0, 0.0, 1.0, 0.0
    i0, i1 = _interval(wx, wy, dx, dy, r_in)
    if i0 > i1:
        return o0, o1, 1.0, 0.0
    return o0, min(o1, i0), max(o0, i1), o1


@njit(cache=True)
def disc_low(wx, wy, dx, dy, az, dz, r0):
    t0, t1 = _interval(wx, wy, dx, dy, r0)
    if t0 > t1:
        return np.inf
    return az + dz * (t0 if dz >= 0.0 else t1)


@njit(cache=True)
def _torus_f(t, wx, wy, dx, dy, az, dz, r0, r):
    rho = math.sqrt((wx - t * dx) ** 2 + (wy - t * dy) ** 2)
    u = rho - r0
    return az + t * dz + r - math.sqrt(max(0.0, r * r - u * u))


@njit(cache=True)
def _torus_df(t, wx, wy, dx, dy, dz, r0, r):
    ex, ey = wx - t * dx, wy - t * dy
    rho = math.sqrt(ex * ex + ey * ey)
    drho_num = -(ex * dx + ey * dy)  # rho' = drho_num / rho
    u = rho - r0
    v = r * r - u * u
    if rho <= 1e-300:
        return dz
    if v <= 0.0:  # on the outer rim the profile is vertical
        return np.inf if drho_num > 0 else (-np.inf if drho_num < 0 else dz)
    return dz + (u / math.sqrt(v)) * (drho_num / rho)


@njit(cache=True)
def _torus_d2f(t, wx, wy, dx, dy, r0, r):
    """f'' of the torus's f: g''(ρ) ρ'² + g'(ρ) ρ'' with ρ'' = c / ρ³ (c = |d|² |w|² − (w·d)²)."""
    ex, ey = wx - t * dx, wy - t * dy
    rho = math.sqrt(ex * ex + ey * ey)
    u = rho - r0
    v = r * r - u * u
    if rho <= 1e-300 or v <= 0.0:
        return np.inf
    drho = -(ex * dx + ey * dy) / rho
    c = max(0.0, (dx * dx + dy * dy) * (wx * wx + wy * wy) - (wx * dx + wy * dy) ** 2)
    sv = math.sqrt(v)
    return (r * r / (v * sv)) * drho * drho + (u / sv) * c / (rho * rho * rho)


@njit(cache=True)
def _convex_min(lo, hi, wx, wy, dx, dy, az, dz, r0, r):
    """Minimum of the torus's f on [lo, hi] (convex there, so f' is nondecreasing): at an end
    where f' does not change sign, else at the root of f', found by Newton steps kept inside
    a bracket that bisection shrinks whenever a step leaves it or stalls (rtsafe): it never
    loses the root, and ends within 2⁻⁵² of the segment, or after 100 steps."""
    if _torus_df(lo, wx, wy, dx, dy, dz, r0, r) >= 0.0:
        t = lo
    elif _torus_df(hi, wx, wy, dx, dy, dz, r0, r) <= 0.0:
        t = hi
    else:
        a, b = lo, hi  # f'(a) < 0 < f'(b)
        t = 0.5 * (a + b)
        step_old = b - a
        for _ in range(100):
            d1 = _torus_df(t, wx, wy, dx, dy, dz, r0, r)
            if d1 == 0.0:
                break
            if d1 < 0.0:
                a = t
            else:
                b = t
            d2 = _torus_d2f(t, wx, wy, dx, dy, r0, r)
            newton = t - d1 / d2 if 0.0 < d2 < np.inf else np.nan
            if not (a < newton < b) or abs(newton - t) > 0.5 * step_old:
                step_old = 0.5 * (b - a)
                t = 0.5 * (a + b)  # bisection
            else:
                step_old = abs(newton - t)
                t = newton
            if b - a <= 2.220446049250313e-16 * (1.0 + abs(t)) or step_old <= 1e-17:
                break
    f = _torus_f(t, wx, wy, dx, dy, az, dz, r0, r)
    return min(f, _torus_f(lo, wx, wy, dx, dy, az, dz, r0, r), _torus_f(hi, wx, wy, dx, dy, az, dz, r0, r))


@njit(cache=True)
def torus_low(wx, wy, dx, dy, az, dz, r0, r, best, own=np.inf):
    """The corner torus's lowest point, or inf; skipped where it cannot beat `best` (a height
    another move reached: a tie with it is solved, for the tie rule) or reach below `own`
    (this move's flat disc: a tie with it is this move's own height either way)."""
    out = np.inf
    a0, a1, b0, b1 = _pieces(wx, wy, dx, dy, r0, r0 + r)
    for lo, hi in ((a0, a1), (b0, b1)):
        if lo > hi:
            continue
        # a lower bound: the linear part's least, plus g at the interval's least ρ (ρ is
        # convex: least at the foot of q on the line, clipped)
        D = dx * dx + dy * dy
        tn = min(hi, max(lo, (wx * dx + wy * dy) / D)) if D > 1e-300 else lo
        rho_n = math.sqrt((wx - tn * dx) ** 2 + (wy - tn * dy) ** 2)
        u = min(max(rho_n - r0, 0.0), r)
        bound = az + dz * (lo if dz >= 0.0 else hi) + r - math.sqrt(max(0.0, r * r - u * u))
        if bound >= min(own, out):
            continue  # no lower than this move's own height elsewhere
        if bound - 1e-12 * (1.0 + abs(bound)) > best:  # (round-off: a bound is never above the truth)
            continue  # (a piece that can tie is solved: of equal heights the lower segment wins)
        out = min(out, _convex_min(lo, hi, wx, wy, dx, dy, az, dz, r0, r))
    return out


@njit(cache=True)
def cone_low(wx, wy, dx, dy, az, dz, rho_t, h_t, k, rho_max):
    """The cone band's lowest point (h = h_t + k (ρ − ρ_t) for ρ_t ≤ ρ ≤ ρ_max), or inf."""
    a0, a1, b0, b1 = _pieces(wx, wy, dx, dy, rho_t, rho_max)
    if a0 > a1 and b0 > b1:
        return np.inf
    D = dx * dx + dy * dy
    p = wx * dx + wy * dy
    c = max(0.0, D * (wx * wx + wy * wy) - p * p)
    # the stationary point of the unbounded cone's f (convex): (D t − p) k = −dz ρ(t)
    t_star = -1.0
    if D > 1e-300 and k * k * D > dz * dz:
        s = -math.copysign(1.0, dz) * abs(dz) * math.sqrt(c / (k * k * D - dz * dz)) if dz != 0.0 else 0.0
        t_star = (p + s) / D
    out = np.inf
    for lo, hi in ((a0, a1), (b0, b1)):
        if lo > hi:
            continue
        for t in (lo, hi, min(hi, max(lo, t_star))):  # (no stationary point: t_star = -1, lo)
            rho = math.sqrt((wx - t * dx) ** 2 + (wy - t * dy) ** 2)
            out = min(out, az + t * dz + h_t + k * (max(rho, rho_t) - rho_t))
    return out


@njit(cache=True)
def tool_low(x, y, ax, ay, az, bx, by, bz, tool, best=np.inf):
    """Lowest z of the tool (a row of tools.Tool.row()) swept from tip A to tip B on the
    vertical line (x, y); +inf when the line misses it. `best`: a height already reached
    there — a primitive that cannot reach it may be skipped (the answer is then > best): an
    answer at or below best is exact."""
    shape = int(tool[T_SHAPE])
    if shape == CENTRED_BALL:  # A and B are the ball's centres
        return capsule_low(x, y, ax, ay, az, bx, by, bz, tool[T_R])
    wx, wy, dx, dy, dz = x - ax, y - ay, bx - ax, by - ay, bz - az
    if shape == BALL:
        R = tool[T_R]
        return capsule_low(x, y, ax, ay, az + R, bx, by, bz + R, R)
    if shape == FLAT:
        return disc_low(wx, wy, dx, dy, az, dz, tool[T_FLAT])
    if shape == BULL:
        z = disc_low(wx, wy, dx, dy, az, dz, tool[T_FLAT])
        return min(z, torus_low(wx, wy, dx, dy, az, dz, tool[T_FLAT], tool[T_CORNER], best, z))
    rt = tool[T_CORNER]
    z = capsule_low(x, y, ax, ay, az + rt, bx, by, bz + rt, rt)
    if min(az, bz) + tool[T_H_T] > min(z, best):
        return z  # the cone stands h_t above the tip at least
    return min(z, cone_low(wx, wy, dx, dy, az, dz, tool[T_RHO_T], tool[T_H_T], tool[T_SLOPE], tool[T_REACH]))


@njit(cache=True)
def profile_at(rho, tool):
    """The tool's profile h(ρ): its surface's height above the tip at ρ from the axis (a row of
    tools.Tool.row(); nondecreasing in ρ). A CENTRED_BALL's is its surface below its centre."""
    shape = int(tool[T_SHAPE])
    if shape == CENTRED_BALL:
        R = tool[T_R]
        return -math.sqrt(max(0.0, R * R - rho * rho))
    if shape == BALL:
        R = tool[T_R]
        return R - math.sqrt(max(0.0, R * R - rho * rho))
    if shape == FLAT:
        return 0.0
    if shape == BULL:
        u = rho - tool[T_FLAT]
        return 0.0 if u <= 0.0 else tool[T_CORNER] - math.sqrt(max(0.0, tool[T_CORNER] * tool[T_CORNER] - u * u))
    rt = tool[T_CORNER]
    if rho <= tool[T_RHO_T]:
        return rt - math.sqrt(max(0.0, rt * rt - rho * rho))
    return tool[T_H_T] + tool[T_SLOPE] * (rho - tool[T_RHO_T])


def tool_low_reference(x: float, y: float, A, B, tool) -> float:
    """The slow twin of `tool_low` for a service.toolpath.cutters.Tool: f(t) = A_z + t dz +
    h(ρ(t)) on the one interval where ρ(t) ≤ ρ_max (found by bisection on the convex ρ²),
    minimised by a golden-section search (f is convex there: h convex and nondecreasing, ρ
    convex). (Plain floats: numpy's operations on the arrays, ten times faster.)"""
    ax, ay, az = (float(v) for v in A)
    bx, by, bz = (float(v) for v in B)
    x, y, R = float(x), float(y), tool.rho_max
    # a line farther than R from the segment's box in XY is farther than R from the axis
    gx = max(min(ax, bx) - x, 0.0, x - max(ax, bx))
    gy = max(min(ay, by) - y, 0.0, y - max(ay, by))
    if math.hypot(gx, gy) > R:
        return math.inf

    def rho(s):
        return math.hypot(ax + s * (bx - ax) - x, ay + s * (by - ay) - y)

    def f(s):
        return az + s * (bz - az) + tool.height(min(rho(s), R))

    lo, hi = 0.0, 1.0
    for _ in range(100):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        if rho(m1) <= rho(m2):
            hi = m2
        else:
            lo = m1
    s_near = (lo + hi) / 2
    if rho(s_near) > R:
        return math.inf

    def edge(inside, outside):
        for _ in range(64):
            mid = (inside + outside) / 2
            if rho(mid) <= R:
                inside = mid
            else:
                outside = mid
        return inside

    s0 = 0.0 if rho(0.0) <= R else edge(s_near, 0.0)
    s1 = 1.0 if rho(1.0) <= R else edge(s_near, 1.0)
    phi = (math.sqrt(5) - 1) / 2
    lo, hi = s0, s1
    c, d = hi - phi * (hi - lo), lo + phi * (hi - lo)
    for _ in range(100):
        if f(c) <= f(d):
            hi = d
        else:
            lo = c
        c, d = hi - phi * (hi - lo), lo + phi * (hi - lo)
    return min(f(s0), f(s1), f((lo + hi) / 2))


def tool_low_sampled(x: float, y: float, A, B, tool, steps: int = 4001) -> float:
    """A brute force: the tool at `steps` positions along the segment, its height over the
    line at each from the profile, the lowest — exact to the sampling only, a check that the
    exact kernels and the twin model the same solid."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    t = np.linspace(0.0, 1.0, steps)
    c = A[None, :] + t[:, None] * (B - A)[None, :]
    rho = np.hypot(c[:, 0] - x, c[:, 1] - y)
    ok = rho <= tool.rho_max
    if not ok.any():
        return math.inf
    return float(min(c[k, 2] + tool.height(rho[k]) for k in np.nonzero(ok)[0]))
