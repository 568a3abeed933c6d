"""Z-buffer of a ball-end tool's envelope (paper section 4.1, eq. 3-4): numba kernels.

The envelope of the ball (radius R) moving along a segment Cm -> CM of ball centres is a
capsule. Its lowest point on the vertical line through (x, y) is, in closed form, the lower
root of (1 - uz^2) t^2 - 2 uz p t + |w|^2 - p^2 - R^2 = 0 (t = z - Cm_z) when the root's foot
p + t uz lies on the segment, else the lowest point of the end spheres, Cz - sqrt(R^2 - d^2).
Segments are binned by rows of the grid so that each thread owns its rows. A tile of a larger
grid is computed with that grid's origin and the tile's offset (i_off, j_off) in it: every
coordinate is then the very float the whole grid would use, and a tiled report is the untiled
one bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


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


BLOCK = 16  # columns of a block of the Z-buffer's bound


@njit(cache=True)
def lowest_first(band, a, b):
    """The segments `band` ordered by their lower end's height (stable)."""
    zlows = np.empty(len(band))
    for m in range(len(band)):
        zlows[m] = min(a[band[m], 2], b[band[m], 2])
    return band[np.argsort(zlows, kind="mergesort")]


@njit(cache=True)
def block_top(zz, j, blk):
    """The highest height of block blk (BLOCK columns) of row j."""
    top = -np.inf
    for c in range(blk * BLOCK, min(zz.shape[1], (blk + 1) * BLOCK)):
        top = max(top, zz[j, c])
    return top


@njit(cache=True)
def bin_segments(a, b, reach, y0, g, ny, band_rows, j_off=0):
    """Segments per band of rows (CSR): a segment goes to every band its shadow (its XY
    segment grown by reach[k]) touches; rows j_off.. of the grid from y0."""
    m = a.shape[0]
    nb = (ny + band_rows - 1) // band_rows
    cnt = np.zeros(nb + 1, np.int64)
    lo = np.empty(m, np.int64)
    hi = np.empty(m, np.int64)
    for k in range(m):
        ymin = min(a[k, 1], b[k, 1]) - reach[k]
        ymax = max(a[k, 1], b[k, 1]) + reach[k]
        j0 = max(0, int(math.ceil((ymin - y0) / g - 1e-9)) - j_off)
        j1 = min(ny - 1, int(math.floor((ymax - y0) / g + 1e-9)) - j_off)
        lo[k], hi[k] = j0, j1
        if j1 < j0:
            continue
        for bi in range(j0 // band_rows, j1 // band_rows + 1):
            cnt[bi + 1] += 1
    for bi in range(nb):
        cnt[bi + 1] += cnt[bi]
    members = np.empty(cnt[nb], np.int64)
    fill = cnt[:nb].copy()
    for k in range(m):
        if hi[k] < lo[k]:
            continue
        for bi in range(lo[k] // band_rows, hi[k] // band_rows + 1):
            members[fill[bi]] = k
            fill[bi] += 1
    return cnt, members, lo, hi


@njit(parallel=True, cache=True)
def zbuffer(a, b, rapid, R, x0, y0, g, nx, ny, band_rows=8, i_off=0, j_off=0):
    """Lowest envelope per grid point, separately for feed and rapid segments.

    a, b : (m, 3) segment start and end ball centres; rapid : (m,) bool; the nx × ny points
    from column i_off and row j_off of the grid x0 + i g, y0 + j g.
    Returns z_feed, z_rapid (ny, nx) (+inf where no segment of that kind reaches),
    seg_feed, seg_rapid (ny, nx) (the segment that made the lowest point, -1 if none), and
    the number of (grid point, segment) pairs evaluated.
    """
    z_feed = np.full((ny, nx), np.inf)
    z_rapid = np.full((ny, nx), np.inf)
    s_feed = np.full((ny, nx), -1, np.int64)
    s_rapid = np.full((ny, nx), -1, np.int64)
    cnt, members, lo, hi = bin_segments(a, b, np.full(a.shape[0], R), y0, g, ny, band_rows, j_off)
    nb = len(cnt) - 1
    pairs = np.zeros(nb, np.int64)
    nblk = (nx + BLOCK - 1) // BLOCK
    for bi in prange(nb):
        r0 = bi * band_rows
        r1 = min(ny, r0 + band_rows)
        npairs = 0
        # the highest height kept in each block of BLOCK columns of the band's rows (feed,
        # rapid): a capsule whose floor is not below it changes none of the block's points
        bmax_f = np.full((r1 - r0, nblk), np.inf)
        bmax_r = np.full((r1 - r0, nblk), np.inf)
        # the band's segments lowest first: the grid then holds its final heights early and
        # the floor test below turns most of the later, higher capsules away. Of equal
        # heights the lower segment number is kept, as in the path's order
        for k in lowest_first(members[cnt[bi] : cnt[bi + 1]], a, b):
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
                # only the columns under the capsule's shadow on this row, not its box
                xl, xh = shadow_on_row(y, ax, ay, bx, by, R)
                if not (xl <= xh):
                    continue  # the row misses it (and inf must not reach an int conversion)
                ia = max(i0, int(math.ceil((xl - x0) / g - 1e-9)) - i_off)
                ib = min(i1, int(math.floor((xh - x0) / g + 1e-9)) - i_off)
                # no point of the capsule over this row is below floor: its centre line is
                # at least dy away across the row (a point kept lower already needs no capsule)
                dy = max(0.0, min(ay, by) - y, y - max(ay, by))
                floor = zlow - math.sqrt(max(0.0, R * R - dy * dy)) - margin
                i = ia
                while i <= ib:
                    blk = i // BLOCK
                    end = min(ib, (blk + 1) * BLOCK - 1)
                    if floor >= bm[j - r0, blk]:
                        i = end + 1
                        continue
                    changed = False
                    for col in range(i, end + 1):
                        zc = zz[j, col]
                        if floor >= zc:
                            continue
                        x = x0 + (col + i_off) * g
                        # the point's floor: the centre line is at least dx along the row and
                        # dy across it away, so no point of the capsule over it is below
                        # zlow - sqrt(R^2 - dx^2 - dy^2); past a segment's ends (most of its
                        # shadow: segments are shorter than the tool) that turns most away
                        dx = max(0.0, xmin - x, x - xmax)
                        h = zlow - zc - margin
                        if h >= 0.0 and h * h >= R * R - dx * dx - dy * dy:
                            continue
                        z = capsule_low(x, y, ax, ay, az, bx, by, bz, R)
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


@njit(parallel=True, cache=True)
def machined_surface(z_feed, z_rapid, s_feed, s_rapid, z_stock, rapid_cut):
    """The feed and rapid passes merged in one pass over the grid: (z_m, the machined height,
    capped by the stock top; seg, the segment that made it; uncut, where no move went below
    the stock; rc, where a rapid went deeper than the feed moves and the stock by more than
    rapid_cut)."""
    ny, nx = z_feed.shape
    z_m = np.empty((ny, nx))
    seg = np.empty((ny, nx), s_feed.dtype)
    uncut = np.empty((ny, nx), np.bool_)
    rc = np.empty((ny, nx), np.bool_)
    for j in prange(ny):
        for i in range(nx):
            zf, zr = z_feed[j, i], z_rapid[j, i]
            z_all = min(zf, zr)
            seg[j, i] = s_rapid[j, i] if zr < zf else s_feed[j, i]
            uncut[j, i] = not (z_all < z_stock)
            z_m[j, i] = min(z_all, z_stock)
            rc[j, i] = zr < min(zf, z_stock) - rapid_cut
    return z_m, seg, uncut, rc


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


def zbuffer_reference(a: np.ndarray, b: np.ndarray, R: float, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Slow twin of `zbuffer` (feed and rapid together): every segment against every point."""
    out = np.full((len(ys), len(xs)), np.inf)
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            for k in range(len(a)):
                out[j, i] = min(out[j, i], capsule_low_reference(x, y, a[k], b[k], R))
    return out
