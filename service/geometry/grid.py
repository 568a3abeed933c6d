"""Grids over the part's XY extent: the checking grid (nested on the part's lower corner) and
the XY index of boxes shared by the projection's faces and the drop-cutter's items."""

from __future__ import annotations

import math

import numpy as np

from service.geometry.kernels.cells import cell_lists
from service.geometry.kernels.data import Index


def grid_axes(box, step: float, window=None) -> tuple[np.ndarray, np.ndarray]:
    """Grid lines from the part's lower corner, x_min + i g: grids of different steps nest.

    box : (x0, y0, z0, x1, y1, z1), mm; window : (x0, y0, x1, y1) or None."""
    x0, y0, x1, y1 = box[0], box[1], box[3], box[4]
    xs = x0 + step * np.arange(int(math.floor((x1 - x0) / step + 1e-9)) + 1)
    ys = y0 + step * np.arange(int(math.floor((y1 - y0) / step + 1e-9)) + 1)
    if window is not None:
        wx0, wy0, wx1, wy1 = window
        xs = xs[(xs >= wx0 - 1e-9) & (xs <= wx1 + 1e-9)]
        ys = ys[(ys >= wy0 - 1e-9) & (ys <= wy1 + 1e-9)]
    return xs, ys


def stride_for(nx: int, ny: int, max_cells: int) -> int:
    """The smallest block size s whose lattice, ceil(nx/s) x ceil(ny/s), is within max_cells."""
    s = max(1, math.ceil(math.sqrt(nx * ny / max_cells)))
    while math.ceil(nx / s) * math.ceil(ny / s) > max_cells:
        s += 1
    return s


def xy_index(box: np.ndarray, grow: float, pad: float, min_cell: float, max_cells: int, *extra: float) -> Index:
    """An XY grid over the boxes (n, 6), padded by `pad`, of square cells of at least
    min_cell and at most max_cells of them, with per cell the boxes within `grow` of it
    (kernels.cells.cell_lists). Index.grid is [x0, y0, cell, nx, ny, *extra]."""
    lo = box[:, :2].min(axis=0) - pad
    hi = box[:, 3:5].max(axis=0) + pad
    cell = max(min_cell, float(np.sqrt((hi - lo).prod() / max_cells)))
    nx, ny = (max(1, int(np.ceil(w / cell))) for w in hi - lo)
    start, members = cell_lists(np.ascontiguousarray(box), grow, lo[0], lo[1], cell, nx, ny)
    return Index(np.array([lo[0], lo[1], cell, nx, ny, *extra], float), start, members)
