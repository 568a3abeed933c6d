"""What stands above a cutter's flutes (the shank, the holder's stack) swept along each
move, against the part's highest points: the deepest intrusion per segment (a collision),
numba kernels and their slow twin."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from service.geometry.kernels.capsule import shadow_on_row
from service.geometry.kernels.cutters import cone_low, disc_low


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
