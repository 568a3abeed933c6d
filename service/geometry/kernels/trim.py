"""In-face tests in UV, exact to the trimming segments: a per-face cell raster over the UV
box (cells out, in, or holding segments), built once per part, then per query point the
segments of its cell only (numba)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True, _nrt=False)
def _cross(ax, ay, bx, by, cx, cy):
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(cache=True, _nrt=False)
def _segments_cross(p1x, p1y, p2x, p2y, q1x, q1y, q2x, q2y):
    d1 = _cross(q1x, q1y, q2x, q2y, p1x, p1y)
    d2 = _cross(q1x, q1y, q2x, q2y, p2x, p2y)
    d3 = _cross(p1x, p1y, p2x, p2y, q1x, q1y)
    d4 = _cross(p1x, p1y, p2x, p2y, q2x, q2y)
    return ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0))


@njit(cache=True)
def _inside_polygon(u, v, seg, s0, s1):
    """Even-odd rule over all trimming segments of a face (ray towards +u)."""
    inside = False
    for k in range(s0, s1):
        ax, ay, bx, by = seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3]
        if (ay > v) != (by > v):
            x = ax + (v - ay) * (bx - ax) / (by - ay)
            if x > u:
                inside = not inside
    return inside


@njit(cache=True, _nrt=False)
def _seg_dist2(px, py, ax, ay, bx, by):
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0.0 else ((px - ax) * dx + (py - ay) * dy) / L2
    t = min(1.0, max(0.0, t))
    ex, ey = ax + t * dx - px, ay + t * dy - py
    return ex * ex + ey * ey


@njit(cache=True, _nrt=False)
def _face_grid(f, uv, band, dims):
    """Face f's raster: (nu, nv, u0, v0, du, dv, pad)."""
    nu, nv = dims[f, 0], dims[f, 1]
    u0, u1, v0, v1 = uv[f, 0], uv[f, 1], uv[f, 2], uv[f, 3]
    return nu, nv, u0, v0, (u1 - u0) / nu, (v1 - v0) / nv, band[f] + 1e-12


@njit(cache=True)
def _seg_cells(seg, k, u0, v0, du, dv, nu, nv, pad):
    """The range of raster cells (i0, i1, j0, j1) the box of segment k, grown by pad, touches."""
    a0 = min(seg[k, 0], seg[k, 2]) - pad
    a1 = max(seg[k, 0], seg[k, 2]) + pad
    b0 = min(seg[k, 1], seg[k, 3]) - pad
    b1 = max(seg[k, 1], seg[k, 3]) + pad
    i0 = max(0, int((a0 - u0) / du))
    i1 = min(nu - 1, int((a1 - u0) / du))
    j0 = max(0, int((b0 - v0) / dv))
    j1 = min(nv - 1, int((b1 - v0) / dv))
    return i0, i1, j0, j1


@njit(cache=True)
def build_raster(uv, seg, seg_start, band, max_cells):
    """Per face a grid over its UV box: cell state (0 out, 1 in, 2 has segments), the state
    of each cell centre, and the segments touching each cell (CSR), for exact in-face tests."""
    F = len(seg_start) - 1
    dims = np.zeros((F, 2), np.int64)
    cell_start = np.zeros(F + 1, np.int64)
    for f in range(F):
        ns = seg_start[f + 1] - seg_start[f]
        n = int(min(max_cells, max(4, 2 * math.sqrt(ns))))
        dims[f, 0] = n
        dims[f, 1] = n
        cell_start[f + 1] = cell_start[f] + n * n
    C = cell_start[F]
    state = np.zeros(C, np.int8)
    centre_in = np.zeros(C, np.bool_)
    count = np.zeros(C + 1, np.int64)
    for f in prange(F):
        nu, nv, u0, v0, du, dv, pad = _face_grid(f, uv, band, dims)
        for k in range(seg_start[f], seg_start[f + 1]):
            i0, i1, j0, j1 = _seg_cells(seg, k, u0, v0, du, dv, nu, nv, pad)
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    count[cell_start[f] + i * nv + j + 1] += 1
        for i in range(nu):
            for j in range(nv):
                c = cell_start[f] + i * nv + j
                cu, cv = u0 + (i + 0.5) * du, v0 + (j + 0.5) * dv
                centre_in[c] = _inside_polygon(cu, cv, seg, seg_start[f], seg_start[f + 1])
    for c in range(C):
        count[c + 1] += count[c]
    members = np.zeros(count[C], np.int64)
    fill = count[:C].copy()
    for f in range(F):
        nu, nv, u0, v0, du, dv, pad = _face_grid(f, uv, band, dims)
        for k in range(seg_start[f], seg_start[f + 1]):
            i0, i1, j0, j1 = _seg_cells(seg, k, u0, v0, du, dv, nu, nv, pad)
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    c = cell_start[f] + i * nv + j
                    members[fill[c]] = k
                    fill[c] += 1
    for c in range(C):
        if count[c + 1] > count[c]:
            state[c] = 2
        else:
            state[c] = 1 if centre_in[c] else 0
    return dims, cell_start, state, centre_in, count, members


@njit(cache=True, _nrt=False)
def in_face_tol(f, u, v, uv, trim, on2):
    """(inside, ambiguous): the UV point against face f's trimming (data.Trims), exact to its
    segments; ambiguous when closer than the face's sampling band to a segment. A point
    within sqrt(on2) of an exact segment is on the boundary, and the closed face holds it."""
    seg, band, dims, cell_start, state = trim.seg, trim.band, trim.dims, trim.cell_start, trim.state
    centre_in, count, members = trim.centre_in, trim.count, trim.members
    u0, u1, v0, v1 = uv[f, 0], uv[f, 1], uv[f, 2], uv[f, 3]
    b = band[f]
    bo = max(b, math.sqrt(on2))
    if u < u0 - bo or u > u1 + bo or v < v0 - bo or v > v1 + bo:
        return False, False
    nu, nv, _, _, du, dv, _ = _face_grid(f, uv, band, dims)
    i = min(nu - 1, max(0, int((u - u0) / du)))
    j = min(nv - 1, max(0, int((v - v0) / dv)))
    c = cell_start[f] + i * nv + j
    st = state[c]
    if st != 2:
        return st == 1, False
    cu, cv = u0 + (i + 0.5) * du, v0 + (j + 0.5) * dv
    inside = centre_in[c]
    amb = False
    b2 = b * b
    on_edge = False
    for m in range(count[c], count[c + 1]):
        k = members[m]
        if _segments_cross(cu, cv, u, v, seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3]):
            inside = not inside
        d2 = _seg_dist2(u, v, seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3])
        if seg[k, 4] != 0.0 and d2 <= b2:
            amb = True
        if d2 <= on2:
            on_edge = True
    # the face is closed: a point on its (exact) boundary belongs to it
    return inside or (on_edge and not amb), amb


@njit(cache=True, _nrt=False)
def in_face(f, u, v, uv, trim):
    """in_face_tol with the boundary taken as exact to 1e-12 in UV."""
    return in_face_tol(f, u, v, uv, trim, 1e-24)
