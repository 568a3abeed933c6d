"""Z-buffer of any of the cutters of service.toolpath.tools (ball, flat, bull-nose, tapered
ball), numba kernels: the lowest point, over each grid line, of the tool swept along each
segment of tip positions A → B (its axis vertical).

Over the vertical line through q, the swept tool is lowest at min over t in [0, 1] of

    f(t) = A_z + t (B_z − A_z) + h(ρ(t)),   ρ(t) = |q − A_xy − t (B − A)_xy|

with h the tool's profile (convex, nondecreasing) where ρ(t) ≤ ρ_max. Each tool is the union
of primitives whose minimum is found exactly:

- flat disc of radius r0 at the tip (flat: r0 = R; bull: r0 = R − r): f is linear on the
  interval where ρ ≤ r0 (a quadratic's roots), so its minimum is at an end — closed form;
- ball (ball: radius R; tapered: the tip ball, radius rt): the capsule of zbuffer.py —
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
from numba import njit, prange

from service.geometry.kernels.zbuffer import BLOCK, bin_segments, block_top, capsule_low, lowest_first, shadow_on_row

BALL, FLAT, BULL, TAPERED = 0, 1, 2, 3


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
    shape = int(tool[0])
    wx, wy, dx, dy, dz = x - ax, y - ay, bx - ax, by - ay, bz - az
    if shape == BALL:
        R = tool[1]
        return capsule_low(x, y, ax, ay, az + R, bx, by, bz + R, R)
    if shape == FLAT:
        return disc_low(wx, wy, dx, dy, az, dz, tool[2])
    if shape == BULL:
        z = disc_low(wx, wy, dx, dy, az, dz, tool[2])
        return min(z, torus_low(wx, wy, dx, dy, az, dz, tool[2], tool[3], best, z))
    rt = tool[3]
    z = capsule_low(x, y, ax, ay, az + rt, bx, by, bz + rt, rt)
    if min(az, bz) + tool[5] > min(z, best):
        return z  # the cone stands h_t above the tip at least
    return min(z, cone_low(wx, wy, dx, dy, az, dz, tool[4], tool[5], tool[6], tool[7]))


@njit(cache=True)
def profile_at(rho, tool):
    """The tool's profile h(ρ): its surface's height above the tip at ρ from the axis (a row of
    tools.Tool.row(); nondecreasing in ρ)."""
    shape = int(tool[0])
    if shape == BALL:
        R = tool[1]
        return R - math.sqrt(max(0.0, R * R - rho * rho))
    if shape == FLAT:
        return 0.0
    if shape == BULL:
        u = rho - tool[2]
        return 0.0 if u <= 0.0 else tool[3] - math.sqrt(max(0.0, tool[3] * tool[3] - u * u))
    rt = tool[3]
    if rho <= tool[4]:
        return rt - math.sqrt(max(0.0, rt * rt - rho * rho))
    return tool[5] + tool[6] * (rho - tool[4])


@njit(parallel=True, cache=True)
def zbuffer_tools(a, b, rapid, tool_of, tools, x0, y0, g, nx, ny, band_rows=8, i_off=0, j_off=0):
    """zbuffer (zbuffer.py) for segments of tip positions a → b, each cut by its tool
    (tool_of (m,) indexes the rows of tools (n, ROW)): z_feed, z_rapid, seg_feed, seg_rapid,
    pairs; a tile from column i_off, row j_off of the grid as there."""
    z_feed = np.full((ny, nx), np.inf)
    z_rapid = np.full((ny, nx), np.inf)
    s_feed = np.full((ny, nx), -1, np.int64)
    s_rapid = np.full((ny, nx), -1, np.int64)
    reach = np.empty(a.shape[0])
    for k in range(a.shape[0]):
        reach[k] = tools[tool_of[k], 7]
    cnt, members, lo, hi = bin_segments(a, b, reach, y0, g, ny, band_rows, j_off)
    nb = len(cnt) - 1
    pairs = np.zeros(nb, np.int64)
    nblk = (nx + BLOCK - 1) // BLOCK
    for bi in prange(nb):
        r0 = bi * band_rows
        r1 = min(ny, r0 + band_rows)
        npairs = 0
        bmax_f = np.full((r1 - r0, nblk), np.inf)  # each block's highest height (zbuffer.py)
        bmax_r = np.full((r1 - r0, nblk), np.inf)
        # lowest first, ties to the lower segment (zbuffer.py). tool_low's answer is exact
        # below the height it is given and equal to it only when the true one is
        for k in lowest_first(members[cnt[bi] : cnt[bi + 1]], a, b):
            tool = tools[tool_of[k]]
            R = reach[k]
            ax, ay, az = a[k, 0], a[k, 1], a[k, 2]
            bx, by, bz = b[k, 0], b[k, 1], b[k, 2]
            i0 = max(0, int(math.ceil((min(ax, bx) - R - x0) / g - 1e-9)) - i_off)
            i1 = min(nx - 1, int(math.floor((max(ax, bx) + R - x0) / g + 1e-9)) - i_off)
            zz = z_rapid if rapid[k] else z_feed
            ss = s_rapid if rapid[k] else s_feed
            bm = bmax_r if rapid[k] else bmax_f
            zlow = min(az, bz)
            xmin, xmax = min(ax, bx), max(ax, bx)
            margin = 1e-9 * (1.0 + abs(zlow) + R)  # round-off: a floor is never above the truth
            for j in range(max(r0, lo[k]), min(r1 - 1, hi[k]) + 1):
                y = y0 + (j + j_off) * g
                xl, xh = shadow_on_row(y, ax, ay, bx, by, R)
                if not (xl <= xh):
                    continue
                ia = max(i0, int(math.ceil((xl - x0) / g - 1e-9)) - i_off)
                ib = min(i1, int(math.floor((xh - x0) / g + 1e-9)) - i_off)
                # the axis passes at least dy from any point of the row: no point of the tool
                # over the row is below floor (a point kept lower already needs no tool_low)
                dy = max(0.0, min(ay, by) - y, y - max(ay, by))
                floor = zlow + profile_at(min(dy, R), tool) - margin
                i = ia
                while i <= ib:
                    blk = i // BLOCK
                    end = min(ib, (blk + 1) * BLOCK - 1)
                    if floor >= bm[j - r0, blk]:
                        i = end + 1
                        continue  # no point of the block is above the floor
                    changed = False
                    for col in range(i, end + 1):
                        zc = zz[j, col]
                        if floor >= zc:
                            continue
                        x = x0 + (col + i_off) * g
                        # the point's floor: the axis passes at least √(dx² + dy²) from it
                        # (zbuffer.py); past the disc's radius it turns most pairs away
                        dx = max(0.0, xmin - x, x - xmax)
                        if dx > 0.0 and zlow + profile_at(min(math.sqrt(dx * dx + dy * dy), R), tool) - margin >= zc:
                            continue
                        z = tool_low(x, y, ax, ay, az, bx, by, bz, tool, zc)
                        if z < zz[j, col] or (z == zz[j, col] and k < ss[j, col]):
                            zz[j, col] = z
                            ss[j, col] = k
                            changed = True
                    if changed:
                        bm[j - r0, blk] = block_top(zz, j, blk)
                    i = end + 1
                npairs += max(0, ib - ia + 1)
        pairs[bi] = npairs
    return z_feed, z_rapid, s_feed, s_rapid, pairs.sum()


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
        d0, d1 = _line_in_shadow(g[0], g[1], g[3], g[4], g[6], g[7], g[9], g[10], tool[7], 2.0 * reach)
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


@njit(cache=True)
def _row_low(x, y, xs, yr, z, i0, i1, tool):
    """Lowest z on the vertical line (x, y) of the tool swept along a pass's segments i0..i1-1
    (tips (xs[i], yr, z[i]); a segment with an end off the part, z NaN, is no move), nearest
    segments first so that each later one is pruned by what is reached."""
    best = np.inf
    c = min(max(i0, int(np.searchsorted(xs, x)) - 1), i1 - 1)
    for m in range(2 * (i1 - i0)):
        i = c + (m + 1) // 2 if m % 2 else c - m // 2  # c, c + 1, c - 1, c + 2, …
        if i < i0 or i >= i1:
            continue
        if z[i] == z[i] and z[i + 1] == z[i + 1]:
            best = min(best, tool_low(x, y, xs[i], yr, z[i], xs[i + 1], yr, z[i + 1], tool, best))
    return best


@njit(cache=True)
def _reach_of(xs, x, reach):
    """The segments of a pass sampled at xs (sorted) that can reach the line at x."""
    n = len(xs)
    return max(0, int(np.searchsorted(xs, x - reach)) - 1), min(n - 1, int(np.searchsorted(xs, x + reach)))


@njit(parallel=True, cache=True)
def cusps(xs, ya, za, yb, zb, tool, X, lo, hi):
    """Where the envelopes of two passes along x meet (tips (xs, ya, za) and (xs, yb, zb);
    NaN off the part): for each k, on the vertical plane x = X[k], the point between
    y = lo[k] and hi[k] (the two passes' contacts there) where pass a's envelope ea(y) and
    pass b's eb(y) cross: (n, 2) its y and z (the lower envelope min(ea, eb) is highest there
    when each tool's envelope is the lower one at its own contact); NaN where either is out
    of reach.

    At y = lo, ea is at the part (a's contact) and eb not below it (b does not enter the
    part), so ea − eb ≤ 0; at hi, ≥ 0 likewise: the bracket always holds a sign change, and
    regula falsi (Illinois) on it, bisecting while an end is infinite, keeps it to 1e-12 mm."""
    n = len(X)
    out = np.full((n, 2), np.nan)
    reach = tool[7]
    for k in prange(n):
        x, y0, y1 = X[k], lo[k], hi[k]
        if not (x == x and y0 == y0 and y1 == y1 and y0 <= y1):
            continue
        i0, i1 = _reach_of(xs, x, reach)
        ea_lo = _row_low(x, y0, xs, ya, za, i0, i1, tool)
        eb_lo = _row_low(x, y0, xs, yb, zb, i0, i1, tool)
        ea_hi = _row_low(x, y1, xs, ya, za, i0, i1, tool)
        eb_hi = _row_low(x, y1, xs, yb, zb, i0, i1, tool)
        g_lo, g_hi = ea_lo - eb_lo, ea_hi - eb_hi
        if not (g_lo == g_lo and g_hi == g_hi):
            continue  # neither tool reaches an end
        if g_hi <= 0.0 or g_lo >= 0.0:
            # one pass's envelope at or below the other's all the way: the far end's height
            y, z = (y1, ea_hi) if g_hi <= 0.0 else (y0, eb_lo)
            if z < np.inf:
                out[k, 0], out[k, 1] = y, z
            continue
        side = 0
        for _ in range(200):
            if y1 - y0 <= 1e-12 * (1.0 + abs(y1)):
                break
            if g_lo > -np.inf and g_hi < np.inf:
                y = y0 - g_lo * (y1 - y0) / (g_hi - g_lo)
                if not (y0 < y < y1):
                    y = 0.5 * (y0 + y1)
            else:
                y = 0.5 * (y0 + y1)
            ea = _row_low(x, y, xs, ya, za, i0, i1, tool)
            eb = _row_low(x, y, xs, yb, zb, i0, i1, tool)
            gy = ea - eb
            if gy == 0.0:
                y0, y1, ea_lo, eb_hi = y, y, ea, eb
                break
            if gy < 0.0:
                y0, g_lo, ea_lo = y, gy, ea
                if side == -1:
                    g_hi *= 0.5  # Illinois: the end kept twice counts half
                side = -1
            else:
                y1, g_hi, eb_hi = y, gy, eb
                if side == 1:
                    g_lo *= 0.5
                side = 1
        z = max(ea_lo, eb_hi)  # a below b at y0, b below a at y1: the crossing's height
        if z < np.inf:
            out[k, 0] = y0 if ea_lo >= eb_hi else y1
            out[k, 1] = z
    return out


@njit(parallel=True, cache=True)
def envelope_between(xs, ya, za, yb, zb, tool, X, Y):
    """The lower envelope of the two passes of `cusps` over the vertical lines (X[k], Y[k, m]):
    (n, M) heights, NaN where neither tool reaches."""
    n, M = Y.shape
    out = np.full((n, M), np.nan)
    reach = tool[7]
    for k in prange(n):
        x = X[k]
        if not x == x:
            continue
        i0, i1 = _reach_of(xs, x, reach)
        for m in range(M):
            z = min(_row_low(x, Y[k, m], xs, ya, za, i0, i1, tool), _row_low(x, Y[k, m], xs, yb, zb, i0, i1, tool))
            if z < np.inf:
                out[k, m] = z
    return out


def cusps_reference(xs, ya, za, yb, zb, tool, X, lo, hi, samples: int = 61) -> np.ndarray:
    """The slow twin of `cusps` for a service.toolpath.tools.Tool: each envelope from
    `tool_low_reference` on every segment of its pass (no order, no pruning); on each plane
    x = X[k], the first of `samples` points of [lo, hi] where a's envelope is no longer below
    b's, then bisection between it and the point before (no regula falsi)."""
    xs, za, zb = (np.asarray(v, float) for v in (xs, za, zb))
    out = np.full((len(X), 2), np.nan)
    R = tool.rho_max

    def env(x, y, yr, z):
        best = math.inf
        for k in range(len(xs) - 1):
            near = min(xs[k], xs[k + 1]) - R <= x <= max(xs[k], xs[k + 1]) + R  # else out of reach: inf
            if near and np.isfinite(z[k]) and np.isfinite(z[k + 1]):
                best = min(best, tool_low_reference(x, y, (xs[k], yr, z[k]), (xs[k + 1], yr, z[k + 1]), tool))
        return best

    for k, x in enumerate(X):
        if not (lo[k] <= hi[k]):
            continue
        ys = np.linspace(lo[k], hi[k], samples)
        g = [env(x, y, ya, za) - env(x, y, yb, zb) for y in ys]
        m = next((j for j in range(samples) if g[j] >= 0), None)
        if m is None:  # a below b all the way: a's height at the far end
            y = ys[-1]
            top = env(x, y, ya, za)
        elif m == 0:  # b below a all the way: b's height at the near end
            y = ys[0]
            top = env(x, y, yb, zb)
        else:
            a, b = ys[m - 1], ys[m]
            for _ in range(60):
                c = (a + b) / 2
                if env(x, c, ya, za) - env(x, c, yb, zb) < 0:
                    a = c
                else:
                    b = c
            y = (a + b) / 2
            top = min(env(x, y, ya, za), env(x, y, yb, zb))
        if math.isfinite(top):
            out[k] = y, top
    return out


def tool_low_reference(x: float, y: float, A, B, tool) -> float:
    """The slow twin of `tool_low` for a service.toolpath.tools.Tool: f(t) = A_z + t dz +
    h(ρ(t)) on the one interval where ρ(t) ≤ ρ_max (found by bisection on the convex ρ²),
    minimised by a golden-section search (f is convex there: h convex and nondecreasing, ρ
    convex)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    R = tool.rho_max

    def rho(s):
        c = A + s * (B - A)
        return math.hypot(c[0] - x, c[1] - y)

    def f(s):
        return A[2] + s * (B[2] - A[2]) + tool.height(min(rho(s), R))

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


@njit(cache=True)
def assembly_prim_low(x, y, ax, ay, az, bx, by, bz, h, r_in, r_out, slope):
    """Lowest z of one primitive of what stands above the flutes (tools.Tool.assembly), swept
    from tip A to tip B: a disc of radius r_out at h above the tip (r_in == r_out), or a cone
    band; inf when the line misses it. A line tangent to it (ρ = r_out) misses it: touching
    is not a collision."""
    wx, wy, dx, dy, dz = x - ax, y - ay, bx - ax, by - ay, bz - az
    if slope == 0.0:
        return disc_low(wx, wy, dx, dy, az + h, dz, r_out * (1 - 1e-12) - 1e-12)
    return cone_low(wx, wy, dx, dy, az + h, dz, r_in, 0.0, slope, r_out * (1 - 1e-12) - 1e-12)


@njit(parallel=True, cache=True)
def assembly_collisions(a, b, tool_of, prims, prim_start, zn, x0, y0, g, block, bmax, i_off=0, j_off=0):
    """Per segment of tip positions a → b, the deepest intrusion of the part into what stands
    above its tool's flutes: zn (ny, nx) the part's highest point on each grid line (-inf
    off the part), prims the rows (h, r_in, r_out, slope) of every tool's assembly, tool t's
    from prim_start[t] to prim_start[t + 1]; bmax the highest zn in each block × block cells,
    which skips a segment whose primitives stay above everything under them. Returns depth
    (m,) (> 0: a collision, zn − the primitive's lowest point), its grid row, column and the
    primitive (-1 where none). A tile from column i_off, row j_off of the grid x0 + i g,
    y0 + j g: zn, bmax and the rows and columns returned are the tile's own."""
    m = a.shape[0]
    ny, nx = zn.shape
    nby, nbx = bmax.shape
    depth = np.zeros(m)
    at_j = np.full(m, -1, np.int64)
    at_i = np.full(m, -1, np.int64)
    at_p = np.full(m, -1, np.int64)
    for k in prange(m):
        t = tool_of[k]
        ax, ay, az = a[k, 0], a[k, 1], a[k, 2]
        bx, by, bz = b[k, 0], b[k, 1], b[k, 2]
        for p in range(prim_start[t], prim_start[t + 1]):
            h, r_in, r_out, slope = prims[p, 0], prims[p, 1], prims[p, 2], prims[p, 3]
            i0 = max(0, int(math.ceil((min(ax, bx) - r_out - x0) / g - 1e-9)) - i_off)
            i1 = min(nx - 1, int(math.floor((max(ax, bx) + r_out - x0) / g + 1e-9)) - i_off)
            j0 = max(0, int(math.ceil((min(ay, by) - r_out - y0) / g - 1e-9)) - j_off)
            j1 = min(ny - 1, int(math.floor((max(ay, by) + r_out - y0) / g + 1e-9)) - j_off)
            if i1 < i0 or j1 < j0:
                continue
            top = -np.inf
            for bj in range(j0 // block, min(nby - 1, j1 // block) + 1):
                for bi in range(i0 // block, min(nbx - 1, i1 // block) + 1):
                    top = max(top, bmax[bj, bi])
            if top <= min(az, bz) + h + depth[k]:
                continue  # nothing under it reaches its lowest point (or beats the deepest found)
            for j in range(j0, j1 + 1):
                y = y0 + (j + j_off) * g
                xl, xh = shadow_on_row(y, ax, ay, bx, by, r_out)
                if not (xl <= xh):
                    continue
                ia = max(i0, int(math.ceil((xl - x0) / g - 1e-9)) - i_off)
                ib = min(i1, int(math.floor((xh - x0) / g + 1e-9)) - i_off)
                for i in range(ia, ib + 1):
                    z = zn[j, i]
                    if z <= min(az, bz) + h + depth[k]:
                        continue
                    low = assembly_prim_low(x0 + (i + i_off) * g, y, ax, ay, az, bx, by, bz, h, r_in, r_out, slope)
                    if z - low > depth[k]:
                        depth[k], at_j[k], at_i[k], at_p[k] = z - low, j, i, p
    return depth, at_j, at_i, at_p


def block_max(zn: np.ndarray, block: int) -> np.ndarray:
    """The highest zn of each block × block cells (-inf where none)."""
    ny, nx = zn.shape
    my, mx = -(-ny // block), -(-nx // block)
    pad = np.full((my * block, mx * block), -np.inf)
    pad[:ny, :nx] = zn
    return pad.reshape(my, block, mx, block).max(axis=(1, 3))


def _prim_height(rho: float, prim: tuple) -> float:
    """The primitive's lowest point at ρ from the axis, above the tip (inf past it)."""
    _name, h, r_in, r_out, slope = prim
    if rho >= r_out * (1 - 1e-12) - 1e-12:
        return math.inf
    return h + (slope * (rho - r_in) if slope and rho > r_in else 0.0)


def _sweep_f(s: float, A: np.ndarray, B: np.ndarray, x: float, y: float, prim: tuple) -> float:
    c = A + s * (B - A)
    return c[2] + _prim_height(math.hypot(c[0] - x, c[1] - y), prim)


def _sweep_low_reference(A: np.ndarray, B: np.ndarray, x: float, y: float, prim: tuple) -> float:
    """The lowest point of a primitive swept along A → B over (x, y): 401 samples, then a
    golden-section search around the best (f is convex where it is finite, and a sample
    lies within 1/400 of the segment of its minimum)."""
    ts = np.linspace(0.0, 1.0, 401)
    vals = np.array([_sweep_f(t, A, B, x, y, prim) for t in ts])
    if not np.isfinite(vals).any():
        return math.inf
    q = int(np.argmin(vals))
    lo, hi = ts[max(0, q - 1)], ts[min(len(ts) - 1, q + 1)]
    phi = (math.sqrt(5) - 1) / 2
    c, d = hi - phi * (hi - lo), lo + phi * (hi - lo)
    for _ in range(80):
        if _sweep_f(c, A, B, x, y, prim) <= _sweep_f(d, A, B, x, y, prim):
            hi = d
        else:
            lo = c
        c, d = hi - phi * (hi - lo), lo + phi * (hi - lo)
    return min(float(vals[q]), _sweep_f((lo + hi) / 2, A, B, x, y, prim))


def assembly_collisions_reference(a, b, tools, tool_of, zn, xs, ys) -> np.ndarray:
    """The slow twin of assembly_collisions' depth: every segment, every primitive of its
    tool's assembly (from the model), every grid point on the part."""
    out = np.zeros(len(a))
    for k in range(len(a)):
        A, B = np.asarray(a[k], float), np.asarray(b[k], float)
        d = B[:2] - A[:2]
        for prim in tools[tool_of[k]].assembly():
            for j, y in enumerate(ys):
                for i, x in enumerate(xs):
                    w = np.array([x, y]) - A[:2]
                    t = min(1.0, max(0.0, float(w @ d) / float(d @ d))) if d @ d > 0 else 0.0
                    if not np.isfinite(zn[j, i]) or np.hypot(*(w - t * d)) >= prim[3]:
                        continue  # off the part, or farther from the move than the piece reaches
                    out[k] = max(out[k], zn[j, i] - _sweep_low_reference(A, B, x, y, prim))
    return out
