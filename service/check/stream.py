"""A report written as its tiles come, in memory set by the tile, not by the grid: each tile's
points appended to points.parquet, added to the statistics (service.check.tally) and to the
raster the maps, renders and the 3D view are drawn from, then let go.

The raster is the grid itself up to RASTER_POINTS points (result.npz then keeps the grid's
heights, its points being points.parquet's rows); past it, one cell of each f × f block,
keeping the block's worst point (the deepest gouge, else the largest excess past the band,
else the largest |e|: the 3D view's choice, service.check.view) and the machined height of
its first grid point (the shaded render's). The tiles' heights are multiples of f, so a block
is never cut in two.
"""

from __future__ import annotations

import io
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Unpack

import numpy as np

from service.check.params import TOLERANCES, CheckParams
from service.check.report import PointsParquet, StoredResult, save_result
from service.check.run import RunOptions, _Setup, _Tile, no_points, run_tiles
from service.check.tally import Chunk, Tally
from service.check.view import badness, choose_blocks
from service.geometry.grid import stride_for
from service.geometry.nominal import NominalPart, nominal_part
from service.toolpath.model import Toolpath

RASTER_POINTS = 1 << 22  # cells of the maps' raster at most (2048 × 2048): the whole grid up to 0.1 mm


def chunk_of(t: _Tile, xs: np.ndarray, ys: np.ndarray) -> Chunk:
    """A tile's points as a Chunk (their machined heights read off its grid)."""
    z = t.z_m[t.jj - t.j0, t.ii - t.i0]
    return Chunk(t.jj, t.ii, xs[t.ii], ys[t.jj], z, t.z_nominal, t.e, t.face, t.status, t.line, t.tool)


class Raster:
    """The check at one cell per f × f block of the grid (f = 1: every point)."""

    def __init__(self, s: _Setup, params: CheckParams, part: NominalPart, f: int):
        self.f, self.band = f, params.band
        self.xs, self.ys = s.xs[::f], s.ys[::f]
        self.nx = len(s.xs)
        self.z_rows: list[np.ndarray] = []
        self.parts: list[tuple[np.ndarray, ...]] = []
        self.params = SimpleNamespace(
            band=params.band, grid_step=params.grid_step * f, tool_radius=params.tool_radius, stride=f
        )
        self.part = SimpleNamespace(face_ids=part.face_ids, face_features=part.face_features)

    def add(self, t: _Tile, c: Chunk) -> None:
        f = self.f
        self.z_rows.append(t.z_m[::f, ::f])
        if f == 1:
            self.parts.append((c.jj, c.ii, c.z_nominal, c.e, c.face, c.status, c.line))
            return
        h = t.z_m.shape[0]
        key = badness(c.e, c.status, self.band)
        chosen, mx, _ = choose_blocks(key, c.jj - t.j0, c.ii, h, self.nx, f)
        cells = np.nonzero(chosen >= 0)[0]
        k = chosen[cells]
        self.parts.append(
            (t.j0 // f + cells // mx, cells % mx, c.z_nominal[k], c.e[k], c.face[k], c.status[k], c.line[k])
        )

    def result(self) -> StoredResult:
        if self.parts:
            jj, ii, z_nominal, e, face, status, line = (np.concatenate(col) for col in zip(*self.parts, strict=True))
        else:
            jj, ii, face, line = (np.zeros(0, np.int64) for _ in range(4))
            z_nominal, e, status = np.zeros(0), np.zeros(0), np.zeros(0, np.int8)
        z = np.concatenate(self.z_rows) if self.z_rows else np.zeros((0, len(self.xs)))
        return StoredResult(
            self.xs, self.ys, z, np.column_stack([jj, ii]).astype(np.int64, copy=False), z_nominal, e, face, status,
            line, self.params, self.part, points_in_parquet=self.f == 1,
        )  # fmt: skip


class _Report:
    """The sink of a streamed check: points.parquet, the statistics and the raster."""

    def __init__(self, s: _Setup, params: CheckParams, part: NominalPart, parquet: Path, raster_points: int):
        self.s = s
        self.rows_multiple = stride_for(len(s.xs), len(s.ys), raster_points)
        band = params.band
        self.tally = Tally(part.face_features, band.lower, band.upper)
        self.raster = Raster(s, params, part, self.rows_multiple)
        self.points = PointsParquet(parquet, part.face_ids, part.face_features)

    def take(self, tile: _Tile) -> None:
        c = chunk_of(tile, self.s.xs, self.s.ys)
        self.tally.add(c)
        self.raster.add(tile, c)
        self.points.add(c)


@dataclass
class StreamedCheck:
    """A check written as it went: what summarize needs (service.check.report), the raster as
    result.npz keeps it, and the points file."""

    params: CheckParams
    xs: np.ndarray
    ys: np.ndarray
    part: NominalPart
    tally: Tally
    raster: StoredResult
    points_parquet: Path
    rapid_cuts: list[dict]
    collisions: list[dict]
    timings: dict[str, float]
    counters: dict[str, float]
    toolpath_points: int
    toolpath_segments: int
    tools: list = field(default_factory=list)
    raster_npz: bytes = b""  # result.npz of the raster (service.check.report.save_result)


def stream_check(
    path: Toolpath,
    params: CheckParams,
    parquet: str | os.PathLike,
    part: NominalPart | None = None,
    *,
    raster_points: int = RASTER_POINTS,
    in_place: bool = False,
    **how: Unpack[RunOptions],
) -> StreamedCheck:
    """The check (service.check.run.run_tiles), its points written to `parquet` as the tiles
    come: into a file beside it until the last, then renamed (the whole file or none); with
    `in_place`, into `parquet` itself, for a caller that renames it when whole (the store,
    service.runtime.storage.Store.keep_file). A check that fails leaves neither."""
    target = Path(parquet)
    tmp = target if in_place else target.with_name(f".{target.name}.{os.getpid()}.tmp")
    part_ = part or nominal_part(params.part)
    sinks: list[_Report] = []

    def sink_for(s: _Setup) -> _Report:
        sinks.append(_Report(s, params, part_, tmp, raster_points))
        return sinks[0]

    try:
        run, _ = run_tiles(path, params, sink_for, part_, **how)
        sink = sinks[0]
        # result.npz compressed while the last tile's points are written: both let go of
        # the GIL, and each was a tenth of a 0.1 mm report
        raster = sink.raster.result()
        with ThreadPoolExecutor(1) as pool:
            npz = pool.submit(_npz_bytes, raster)
            sink.points.close()
            raster_npz = npz.result()
        s = run.setup
        if s.wanted is not None and not sink.tally.points:
            raise no_points()
        if tmp != target:
            os.replace(tmp, target)
    except BaseException:
        for r in sinks:
            r.points.abandon()
        tmp.unlink(missing_ok=True)
        raise
    report = how.get("progress") or (lambda f, st: None)
    report(1.0, "done")
    collisions = run.events.collisions(path, s, how.get("tol", TOLERANCES))
    return StreamedCheck(
        params, s.xs, s.ys, part_, sink.tally, raster, target, run.events.rapid_cuts(path, s.seg_end), collisions,
        run.timings, run.counters, len(path), len(s.a), s.tools, raster_npz,
    )  # fmt: skip


def _npz_bytes(raster: StoredResult) -> bytes:
    buf = io.BytesIO()
    save_result(raster, buf)
    return buf.getvalue()
