"""What a check will cost, known before it is queued: the grid points it projects, plus the
grid cells the Z-buffer visits (under the tool's footprint, a band 2R wide along each
segment and 2R beyond its ends). A job over the limit is refused with what to change, not
found out after a worker has spent its time limit or its memory on it."""

from __future__ import annotations

import numpy as np

from cad.layout import FOOTPRINT
from service.check.params import RASTER_POINTS, TILE_POINTS, CheckLimits, CheckParams, PartModel
from service.errors import LimitError
from service.geometry.grid import grid_axes
from service.toolpath.model import Toolpath

# measured peak resident memory of a worker on a check (bench/checking.py, a report streamed
# as its tiles come: service.check.stream): ~0.5 GiB with the part and its kernels loaded, then
# ~300 bytes per grid point of one tile (its grids, its points, the projection's work) and of
# the raster kept for the maps (every point up to RASTER_POINTS, then a cell per block): a
# whole-part report costs the same memory at 0.1 mm and at 0.02 mm
WORKER_BASE_BYTES = 600_000_000
BYTES_PER_TILE_POINT = 220
BYTES_PER_RASTER_CELL = 80


# what a report's files take, measured (whole-part reports at 1, 0.5 and 0.25 mm: 40,401 to
# 641,601 points): points.csv 78 bytes a point, points.parquet 1.5, result.npz 0.1; the 3D view
# 31 a point up to its 4.9 MB; report.json, maps and renders some 400 KB
FILE_BYTES_PER_POINT = 80
VIEW_BYTES_PER_POINT, VIEW_BYTES_MAX = 32, 5 << 20
FILE_BYTES_FIXED = 512 << 10


def files_estimate(n_grid: int) -> int:
    """The bytes a report of n_grid points will write, a little over (reserved of its tenant's
    quota at admission, given back as they are written)."""
    return FILE_BYTES_PER_POINT * n_grid + min(VIEW_BYTES_PER_POINT * n_grid, VIEW_BYTES_MAX) + FILE_BYTES_FIXED


def grid_size(params: CheckParams) -> int:
    """Grid points of the check: the part's box (the test part's: its block's footprint), or
    the window, at the grid step."""
    if isinstance(params.part, PartModel):
        box = params.part.program_box()
    else:
        x0, y0, x1, y1 = FOOTPRINT
        box = (x0, y0, 0.0, x1, y1, 0.0)
    xs, ys = grid_axes(box, params.grid_step, params.window)
    return len(xs) * len(ys)


def job_cost(path: Toolpath, params: CheckParams) -> tuple[int, float]:
    """(grid points, cost): cost = grid points + Σ over segments of (L + 2R)·2R / g², the cells
    under the tool along each, clipped to the grid."""
    n_grid = grid_size(params)
    r, g = params.tool_radius, params.grid_step
    p = path.points[:, :2]
    length = np.hypot(*(p[1:] - p[:-1]).T) if len(p) > 1 else np.zeros(0)
    cells = np.minimum((length + 2 * r) * (2 * r) / (g * g), n_grid)
    return n_grid, float(n_grid + cells.sum() + (2 * r / g) ** 2 * int(path.breaks.sum()))


def check_cost(path: Toolpath, params: CheckParams, limits: CheckLimits) -> int:
    """Raise LimitError, saying what to change, when the check is over a limit; its grid size."""
    n_grid, cost = job_cost(path, params)
    if n_grid > limits.max_grid_points:
        raise LimitError(
            "max_grid_points",
            f"grid_step {params.grid_step} mm gives {n_grid:,} grid points, over the limit of "
            f"{limits.max_grid_points:,}: use a larger grid_step or a smaller region",
        )
    if len(path) - 1 > limits.max_segments:
        raise LimitError(
            "max_segments", f"the toolpath has {len(path) - 1:,} segments, over the limit of {limits.max_segments:,}"
        )
    need = (
        WORKER_BASE_BYTES
        + BYTES_PER_TILE_POINT * min(n_grid, TILE_POINTS)
        + BYTES_PER_RASTER_CELL * min(n_grid, RASTER_POINTS)
    )
    if need > limits.max_memory_bytes:
        raise LimitError(
            "max_memory_bytes",
            f"grid_step {params.grid_step} mm gives {n_grid:,} grid points, about {need / 2**30:.1f} GiB of memory, "
            f"over the limit of {limits.max_memory_bytes / 2**30:.1f} GiB: use a larger grid_step or a smaller region",
        )
    if cost > limits.max_cost:
        factor = cost / limits.max_cost
        raise LimitError(
            "max_cost",
            f"this check would visit {cost:.3g} grid cells (tool radius {params.tool_radius:g} mm over "
            f"{len(path):,} points at grid_step {params.grid_step:g} mm), over the limit of {limits.max_cost:.3g}: "
            f"use a grid_step about {factor**0.5:.2g} times larger, a smaller region, or fewer points",
        )
    return n_grid
