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
import uuid
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Unpack

import numpy as np

from service.check.params import RASTER_POINTS, TOLERANCES, CheckParams
from service.check.run import Merge, RunOptions, Setup, Tile, no_points, run_tiles
from service.check.stored import PointsParquet, ResultWriter, StoredResult, load_result, point_arrays
from service.check.tally import Chunk, Tally
from service.check.view import badness, choose_blocks
from service.errors import EngineError
from service.geometry.grid import stride_for
from service.geometry.nominal import NominalPart, nominal_part
from service.toolpath.model import Toolpath


def chunk_of(t: Tile, xs: np.ndarray, ys: np.ndarray) -> Chunk:
    """A tile's points as a Chunk (their machined heights read off its grid)."""
    z = t.z_m[t.jj - t.j0, t.ii - t.i0]
    return Chunk(t.jj, t.ii, xs[t.ii], ys[t.jj], z, t.z_nominal, t.e, t.face, t.status, t.line, t.tool)


class Raster:
    """The check at one cell per f × f block of the grid (f = 1: every point, which are
    points.parquet's rows), written to result.npz as the tiles come (ResultWriter)."""

    def __init__(self, xs: np.ndarray, ys: np.ndarray, params: CheckParams, face_ids, face_features, f: int):
        self.f, self.band = f, params.band
        self.xs, self.ys = xs[::f], ys[::f]
        self.nx = len(xs)
        self.parts: list[tuple[np.ndarray, ...]] = []
        grid = SimpleNamespace(
            band=params.band, grid_step=params.grid_step * f, tool_radius=params.tool_radius, stride=f
        )
        part = SimpleNamespace(face_ids=face_ids, face_features=face_features)
        self.out = ResultWriter(self.xs, self.ys, grid, part)

    def add(self, t: Tile, c: Chunk) -> None:
        f = self.f
        self.out.rows(t.z_m[::f, ::f])
        if f == 1:
            return
        h = t.z_m.shape[0]
        key = badness(c.e, c.status, self.band)
        chosen, mx, _ = choose_blocks(key, c.jj - t.j0, c.ii, h, self.nx, f)
        cells = np.nonzero(chosen >= 0)[0]
        k = chosen[cells]
        self.parts.append(
            (t.j0 // f + cells // mx, cells % mx, c.z_nominal[k], c.e[k], c.face[k], c.status[k], c.line[k])
        )

    def npz(self) -> bytes:
        """result.npz, whole."""
        if self.f == 1:
            return self.out.finish()
        if self.parts:
            jj, ii, z_nominal, e, face, status, line = (np.concatenate(col) for col in zip(*self.parts, strict=True))
        else:
            jj, ii, face, line = (np.zeros(0, np.int64) for _ in range(4))
            z_nominal, e, status = np.zeros(0), np.zeros(0), np.zeros(0, np.int8)
        return self.out.finish(point_arrays(np.column_stack([jj, ii]), z_nominal, e, face, status, line))

    def abandon(self) -> None:
        self.out.abandon()


@dataclass
class Written:
    """What a report's merge made: the statistics, and result.npz — its bytes where it ran
    here, `npz_file` where it ran elsewhere (then b"")."""

    tally: Tally
    raster_npz: bytes


class ReportMerge(Merge):
    """The merge of a streamed report: each tile's points appended to points.parquet, added to
    the statistics and to the raster, then let go. Plain arrays and paths: it runs here or on
    a Dask worker (service.check.engines), where `npz_file` (on the shared folder) takes the
    raster instead of the bytes sent back."""

    def __init__(self, s: Setup, params: CheckParams, part: NominalPart, parquet: Path, raster_points: int,
                 npz_file: Path | None = None):  # fmt: skip
        self.xs, self.ys, self.params = s.xs, s.ys, params
        self.face_ids, self.face_features = np.asarray(part.face_ids), np.asarray(part.face_features)
        self.parquet, self.npz_file = str(parquet), None if npz_file is None else str(npz_file)
        self.rows_multiple = stride_for(len(s.xs), len(s.ys), raster_points)

    def merge(self, tiles: Iterator[Tile]) -> Written:
        band = self.params.band
        tally = Tally(self.face_features, band.lower, band.upper)
        raster = Raster(self.xs, self.ys, self.params, self.face_ids, self.face_features, self.rows_multiple)
        points = PointsParquet(self.parquet, self.face_ids, self.face_features)
        try:
            for tile in tiles:
                c = chunk_of(tile, self.xs, self.ys)
                tally.add(c)
                raster.add(tile, c)
                points.add(c)
            # result.npz finished while the last tile's points are written: both let go of
            # the GIL
            with ThreadPoolExecutor(1) as pool:
                npz = pool.submit(raster.npz)
                points.close()
                data = npz.result()
        except BaseException:
            points.abandon()
            raster.abandon()
            raise
        if self.npz_file is None:
            return Written(tally, data)
        Path(self.npz_file).write_bytes(data)
        return Written(tally, b"")


@dataclass
class StreamedCheck:
    """A check written as it went: what summarize needs (service.check.report), the raster as
    result.npz keeps it, and the points file."""

    params: CheckParams
    xs: np.ndarray
    ys: np.ndarray
    part: NominalPart
    tally: Tally
    points_parquet: Path
    rapid_cuts: list[dict]
    collisions: list[dict]
    timings: dict[str, float]
    counters: dict[str, float]
    toolpath_points: int
    toolpath_segments: int
    tools: list = field(default_factory=list)
    raster_npz: bytes = b""  # result.npz of the raster (service.check.stored.ResultWriter)
    raster_file: Path | None = None  # or the file it is in, when the merge ran elsewhere

    def stored_raster(self) -> StoredResult:
        """The raster as result.npz keeps it (its points read back from points.parquet where
        it keeps none): what the maps, renders and 3D view are drawn from."""
        npz = self.raster_file if self.raster_file is not None else io.BytesIO(self.raster_npz)
        return load_result(npz, self.points_parquet)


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
    service.runtime.storage.Store.keep_file). On an engine whose merge runs elsewhere (Dask),
    result.npz is a file beside it too (raster_file), and both paths must be on the folder
    the cluster shares. A check that fails leaves none of them."""
    target = Path(parquet)
    tmp = target if in_place else target.with_name(f".{target.name}.{os.getpid()}.tmp")
    engine = how.get("engine")
    npz_file = (
        target.with_name(f".result.npz.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
        if getattr(engine, "remote", False)
        else None
    )
    part_ = part or nominal_part(params.part)
    try:
        run, _ = run_tiles(
            path, params, lambda s: ReportMerge(s, params, part_, tmp, raster_points, npz_file), part_, **how
        )
        written: Written = run.merged
        s = run.setup
        if s.wanted is not None and not written.tally.points:
            raise no_points()
        for f in (tmp, npz_file):
            if f is not None and not f.exists():
                raise EngineError(
                    f"the cluster's merge wrote {f}, which is not here: the API and every Dask worker must share "
                    "one data folder (MILLCERT_DATA_DIR) at the same path"
                )
        if tmp != target:
            os.replace(tmp, target)
    except BaseException:
        for f in (tmp, npz_file):
            if f is not None:
                f.unlink(missing_ok=True)
        raise
    report = how.get("progress") or (lambda f, st: None)
    report(1.0, "done")
    collisions = run.events.collisions(path, s, how.get("tol", TOLERANCES))
    return StreamedCheck(
        params, s.xs, s.ys, part_, written.tally, target, run.events.rapid_cuts(path, s.seg_end),
        collisions, run.timings, run.counters, len(path), len(s.a), s.tools, written.raster_npz, npz_file,
    )  # fmt: skip
