"""XY cell lists: per cell of a grid, the boxes that come within a distance of it (the face
index of the projection, the item index of the drop-cutter; see geometry.grid.xy_index)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True)
def _cell_range(box, k, grow, x0, y0, cell, nx, ny):
    """The XY cells (i0, i1, j0, j1) that box k grown by `grow` touches."""
    i0 = max(0, int(math.floor((box[k, 0] - grow - x0) / cell)))
    i1 = min(nx - 1, int(math.floor((box[k, 3] + grow - x0) / cell)))
    j0 = max(0, int(math.floor((box[k, 1] - grow - y0) / cell)))
    j1 = min(ny - 1, int(math.floor((box[k, 4] + grow - y0) / cell)))
    return i0, i1, j0, j1


@njit(cache=True)
def cell_lists(box, grow, x0, y0, cell, nx, ny):
    """Per XY cell, the boxes (rows of box, in their order) that come within `grow` of it,
    as CSR: (start (nx ny + 1,), members). The face index of the projection (a point of a
    cell whose nearest point found among its faces lies within grow has its answer: every
    other face is farther), and the drop-cutter's index (grow = R)."""
    counts = np.zeros(nx * ny + 1, np.int64)
    for k in range(box.shape[0]):
        i0, i1, j0, j1 = _cell_range(box, k, grow, x0, y0, cell, nx, ny)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                counts[j * nx + i + 1] += 1
    start = np.cumsum(counts)
    members = np.empty(start[-1], np.int64)
    fill = start[:-1].copy()
    for k in range(box.shape[0]):
        i0, i1, j0, j1 = _cell_range(box, k, grow, x0, y0, cell, nx, ny)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                members[fill[j * nx + i]] = k
                fill[j * nx + i] += 1
    return start, members


@njit(parallel=True, cache=True)
def box_distance(points, box):
    """Per point, the distance to the nearest of the boxes (rows x0, y0, z0, x1, y1, z1); 0
    inside one. A lower bound of the distance to whatever each box holds."""
    out = np.empty(points.shape[0])
    for i in prange(points.shape[0]):
        best = np.inf
        for k in range(box.shape[0]):
            d2 = 0.0
            for c in range(3):
                q = points[i, c]
                if q < box[k, c]:
                    d2 += (box[k, c] - q) ** 2
                elif q > box[k, 3 + c]:
                    d2 += (q - box[k, 3 + c]) ** 2
            if d2 < best:
                best = d2
        out[i] = math.sqrt(best)
    return out


def box_distance_reference(points, box):
    """box_distance's slow twin, in numpy."""
    q = np.asarray(points, np.float64)[:, None, :]
    gap = np.maximum(np.maximum(box[None, :, :3] - q, q - box[None, :, 3:]), 0.0)
    return np.sqrt((gap * gap).sum(axis=2)).min(axis=1)
