"""The Z-buffer (paper section 4.1): on each vertical line of the grid, the lowest point of
every cutter swept along every segment, separately for feed and rapid moves; numba kernels.

One loop for every cutter (its primitives in kernels.cutters; the ball of the paper's
eq. 3-4 is the capsule of kernels.capsule, given by its centres). Segments are binned by bands
of rows so that each thread owns its rows, and taken lowest first; a bound per block of
columns and per point turns away the segments that cannot lower it. A tile of a larger grid is
computed with that grid's origin and the tile's offset (i_off, j_off) in it: every coordinate
is then the very float the whole grid would use, and a tiled report is the untiled one bit for
bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cad.kinds import CENTRED_BALL, T_R, T_REACH, T_SHAPE, TOOL_ROW
from service.geometry.kernels.capsule import capsule_low_reference, shadow_on_row
from service.geometry.kernels.cutters import profile_at, tool_low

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
def zbuffer_tools(a, b, rapid, tool_of, tools, x0, y0, g, nx, ny, band_rows=8, i_off=0, j_off=0):
    """The lowest point on each grid line of the cutters swept along segments a → b (tips; a
    CENTRED_BALL's centres), each cut by its tool (tool_of (m,) indexes the rows of tools
    (n, TOOL_ROW)): z_feed, z_rapid, seg_feed, seg_rapid, pairs as `zbuffer`; a tile from
    column i_off, row j_off of the grid x0 + i g, y0 + j g."""
    z_feed = np.full((ny, nx), np.inf)
    z_rapid = np.full((ny, nx), np.inf)
    s_feed = np.full((ny, nx), -1, np.int64)
    s_rapid = np.full((ny, nx), -1, np.int64)
    reach = np.empty(a.shape[0])
    for k in range(a.shape[0]):
        reach[k] = tools[tool_of[k], T_REACH]
    cnt, members, lo, hi = bin_segments(a, b, reach, y0, g, ny, band_rows, j_off)
    nb = len(cnt) - 1
    pairs = np.zeros(nb, np.int64)
    nblk = (nx + BLOCK - 1) // BLOCK
    for bi in prange(nb):
        r0 = bi * band_rows
        r1 = min(ny, r0 + band_rows)
        npairs = 0
        # the highest height kept in each block of BLOCK columns of the band's rows (feed,
        # rapid): a tool whose floor is not below it changes none of the block's points
        bmax_f = np.full((r1 - r0, nblk), np.inf)
        bmax_r = np.full((r1 - r0, nblk), np.inf)
        # the band's segments lowest first: the grid then holds its final heights early and
        # the floor tests below turn most of the later, higher tools away. Of equal heights
        # the lower segment number is kept, as in the path's order. tool_low's answer is exact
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
                # only the columns under the tool's shadow on this row, not its box
                xl, xh = shadow_on_row(y, ax, ay, bx, by, R)
                if not (xl <= xh):
                    continue  # the row misses it (and inf must not reach an int conversion)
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
                        # the point's floor: the axis passes at least √(dx² + dy²) from it, dx
                        # along the row and dy across; past a segment's ends (most of its
                        # shadow: segments are shorter than the tool) that turns most away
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


def zbuffer(a, b, rapid, R, x0, y0, g, nx, ny, band_rows=8, i_off=0, j_off=0):
    """The ball's Z-buffer: lowest envelope per grid point, separately for feed and rapid
    segments (zbuffer_tools with one ball, given by its centres).

    a, b : (m, 3) segment start and end ball centres; rapid : (m,) bool; the nx × ny points
    from column i_off and row j_off of the grid x0 + i g, y0 + j g.
    Returns z_feed, z_rapid (ny, nx) (+inf where no segment of that kind reaches),
    seg_feed, seg_rapid (ny, nx) (the segment that made the lowest point, -1 if none), and
    the number of (grid point, segment) pairs evaluated.
    """
    ball = np.zeros((1, TOOL_ROW))
    ball[0, T_SHAPE], ball[0, T_R], ball[0, T_REACH] = CENTRED_BALL, R, R
    tool_of = np.zeros(len(a), np.int64)
    return zbuffer_tools(a, b, rapid, tool_of, ball, x0, y0, g, nx, ny, band_rows, i_off, j_off)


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


def zbuffer_reference(a: np.ndarray, b: np.ndarray, R: float, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Slow twin of `zbuffer` (feed and rapid together): every segment against every point."""
    out = np.full((len(ys), len(xs)), np.inf)
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            for k in range(len(a)):
                out[j, i] = min(out[j, i], capsule_low_reference(x, y, a[k], b[k], R))
    return out
