"""A check as it is stored: points.parquet (every grid point on the part, at full
precision), result.npz (the grid's machined heights; the points too for a result that does not
stream them) written as the tiles come or all at once, read back as a StoredResult; and
points.csv made from points.parquet."""

from __future__ import annotations

import csv
import io
import os
import zipfile
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, BinaryIO, TextIO

import numpy as np

from service.check.run import CheckResult
from service.check.statuses import STATUSES
from service.check.tally import Chunk
from service.csv_cells import text_cell

CSV_HEADER = ["x", "y", "z_machined", "z_nominal", "deviation", "face", "feature", "status", "toolpath_line"]


def write_points_csv(parquet: str | os.PathLike, out: TextIO | str | os.PathLike) -> None:
    """points.csv from points.parquet, a row group at a time: x,y,z_machined,z_nominal,
    deviation,face,feature,status,toolpath_line — one row per grid point on the part
    (deviation empty where not evaluated)."""
    if isinstance(out, (str, os.PathLike)):
        with open(out, "w", newline="") as f:
            write_points_csv(parquet, f)
        return
    import pyarrow.parquet as pq

    w = csv.writer(out, lineterminator="\n")
    w.writerow(CSV_HEADER)
    with pq.ParquetFile(parquet) as pf:
        for batch in pf.iter_batches(batch_size=1 << 16):
            cols = batch.to_pydict()
            for x, y, zm, zn, e, fid, feat, st, line in zip(*(cols[c] for c in CSV_HEADER), strict=True):
                w.writerow(
                    [
                        f"{x:.6f}",
                        f"{y:.6f}",
                        f"{zm:.9f}",
                        f"{zn:.9f}",
                        "" if e is None else f"{e:.9f}",
                        text_cell(fid or ""),
                        text_cell(feat or ""),
                        st,
                        line,
                    ]
                )


PARQUET_ROW_GROUP = 1 << 20  # rows per row group at most: a reader can take the points a million at a time


DICTIONARY_COLUMNS = ["x", "y", "face", "feature", "status", "toolpath_line"]


class PointsParquet:
    """points.parquet written a chunk of points at a time (service.check.tally.Chunk), at full
    precision: x, y, z_machined, z_nominal, deviation (null where not evaluated), face, feature
    and status (dictionary-encoded), toolpath_line — one row per grid point on the part, in the
    grid's row order. Each chunk is encoded and written by a thread of its own while the next
    tile is computed (pyarrow lets go of the GIL); one chunk at most waits, and a failed write
    is raised by the next add or by close."""

    def __init__(self, path: str | os.PathLike, face_ids, face_features):
        import pyarrow as pa

        self.path = path
        self.face_ids = pa.array([str(f) for f in face_ids], pa.string())
        self.features = pa.array([str(f) for f in face_features], pa.string())
        self.statuses = pa.array(list(STATUSES), pa.string())
        self.writer: Any = None
        self._pool: ThreadPoolExecutor | None = None
        self._pending: Future | None = None

    def add(self, c: Chunk) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        face_no = np.asarray(c.face)
        face = pa.array(np.maximum(face_no, 0).astype(np.int32), mask=face_no < 0)  # null: no face there
        e = np.asarray(c.e, np.float64)
        table = pa.table(
            {
                "x": pa.array(np.asarray(c.x, np.float64)),
                "y": pa.array(np.asarray(c.y, np.float64)),
                "z_machined": pa.array(np.asarray(c.z_machined, np.float64)),
                "z_nominal": pa.array(np.asarray(c.z_nominal, np.float64)),
                "deviation": pa.array(e, mask=~np.isfinite(e)),
                "face": pa.DictionaryArray.from_arrays(face, self.face_ids),
                "feature": pa.DictionaryArray.from_arrays(face, self.features),
                "status": pa.DictionaryArray.from_arrays(pa.array(np.asarray(c.status, np.int32)), self.statuses),
                "toolpath_line": pa.array(np.asarray(c.line, np.int64)),
            }
        )
        if self.writer is None:
            # dictionaries where values repeat (grid coordinates, lines, the categories); the
            # heights and deviations do not, and trying them was a third of the writing
            self.writer = pq.ParquetWriter(
                self.path, table.schema, compression="zstd", use_dictionary=DICTIONARY_COLUMNS
            )
        self._wait()
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="points.parquet")
        self._pending = self._pool.submit(self.writer.write_table, table, row_group_size=PARQUET_ROW_GROUP)

    def _wait(self) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def close(self) -> None:
        """Every chunk written and the file's footer (an empty check: a file of no row)."""
        try:
            if self.writer is None:
                ints, floats = np.zeros(0, np.int64), np.zeros(0)
                self.add(Chunk(ints, ints, floats, floats, floats, floats, floats, ints, ints, ints, None))
            self._wait()
            writer, self.writer = self.writer, None
            writer.close()  # the footer: a full disk here fails the check
        finally:
            self.abandon()

    def abandon(self) -> None:
        """The writer let go whatever happened to it (a check that failed: its file is deleted)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.exception()  # waited for; its error, if any, is the failed check's business
        if self.writer is not None:
            writer, self.writer = self.writer, None
            try:
                writer.close()
            except OSError:
                pass  # a full disk: the file is being thrown away
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


def write_points_parquet(res: Result, out: str | os.PathLike) -> None:
    """points.parquet of a whole check in memory."""
    w = PointsParquet(out, res.part.face_ids, res.part.face_features)
    jj, ii = res.ij[:, 0], res.ij[:, 1]
    w.add(
        Chunk(jj, ii, res.xs[ii], res.ys[jj], res.z_machined[jj, ii], res.z_nominal, res.e, res.face, res.status,
              res.line, getattr(res, "tool", None))
    )  # fmt: skip
    w.close()


@dataclass
class StoredResult:
    """The arrays of a CheckResult that the CSV and the maps need, as saved in result.npz."""

    xs: np.ndarray
    ys: np.ndarray
    z_machined: np.ndarray
    ij: np.ndarray
    z_nominal: np.ndarray
    e: np.ndarray
    face: np.ndarray
    status: np.ndarray
    line: np.ndarray
    params: SimpleNamespace
    part: SimpleNamespace
    # the per-point arrays are points.parquet's rows (a streamed raster of every grid point):
    # result.npz then keeps the grid's heights only, and reads the points back from beside it
    points_in_parquet: bool = False


Result = CheckResult | StoredResult  # what the CSV and the maps are drawn from


def _grid_arrays(xs, ys, params, part) -> dict[str, Any]:
    """result.npz's arrays beside the machined heights and the points."""
    return dict(
        xs=xs,
        ys=ys,
        band=np.array([params.band.lower, params.band.upper]),
        grid_step=params.grid_step,
        stride=getattr(params, "stride", 1),
        tool_radius=params.tool_radius,
        face_ids=part.face_ids,
        face_features=part.face_features,
    )


def point_arrays(ij, z_nominal, e, face, status, line) -> dict[str, np.ndarray]:
    """result.npz's per-point arrays, in the types it keeps them in."""
    return dict(
        ij=ij.astype(np.int32, copy=False),
        z_nominal=z_nominal,
        e=e,
        face=face.astype(np.int32, copy=False),
        status=status,
        line=line.astype(np.int64, copy=False),
    )


def _write_npy(zf: zipfile.ZipFile, name: str, a) -> None:
    with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
        np.lib.format.write_array(f, np.asanyarray(a), allow_pickle=False)


def save_result(res, file: str | os.PathLike | BinaryIO) -> None:
    """result.npz of a whole result at once (what ResultWriter writes as a check goes): what
    np.savez_compressed writes, at zlib's fastest level (its floats hardly compress at any
    level, and level 6 spent 4.3 s of a 0.1 mm report). A raster of every grid point whose
    points are in points.parquet keeps only the grid's heights: the rest would be the same
    numbers twice (and 1 s of a 0.1 mm report)."""
    out = ResultWriter(res.xs, res.ys, res.params, res.part)
    out.rows(res.z_machined)
    points = None
    if not getattr(res, "points_in_parquet", False):
        points = point_arrays(res.ij, res.z_nominal, res.e, res.face, res.status, res.line)
    data = out.finish(points)
    if isinstance(file, (str, os.PathLike)):
        Path(file).write_bytes(data)
    else:
        file.write(data)


class ResultWriter:
    """result.npz written as a check goes (save_result: a whole result at once): the machined heights
    a block of rows at a time, each compressed by a thread of its own while the next tile is
    computed (zlib lets go of the GIL; at the end of a 0.1 mm report this was 0.2-0.3 s), the
    rest when it ends."""

    def __init__(self, xs, ys, params, part):
        self.grid = _grid_arrays(xs, ys, params, part)
        self.shape = (len(ys), len(xs))
        self.rows_written = 0
        self.buf = io.BytesIO()
        self.zf = zipfile.ZipFile(self.buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1)
        self.z = self.zf.open("z_machined.npy", "w", force_zip64=True)
        header = {"descr": np.lib.format.dtype_to_descr(np.dtype(np.float64)), "fortran_order": False}
        np.lib.format.write_array_header_1_0(self.z, {**header, "shape": self.shape})
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="result.npz")
        self._pending: Future | None = None

    def rows(self, z: np.ndarray) -> None:
        """The next rows of the heights, (h, nx)."""
        z = np.ascontiguousarray(z, np.float64)
        if z.ndim != 2 or z.shape[1] != self.shape[1] or self.rows_written + z.shape[0] > self.shape[0]:
            raise ValueError(f"rows {z.shape} do not continue heights of {self.shape}")
        self._wait()
        self._pending = self._pool.submit(self.z.write, z.reshape(-1).data)  # z's own buffer, not a copy
        self.rows_written += z.shape[0]

    def _wait(self) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def finish(self, points: dict[str, np.ndarray] | None = None) -> bytes:
        """The file's bytes, with the points of a raster that keeps its own (None: they are
        points.parquet's rows)."""
        try:
            self._wait()
            if self.rows_written != self.shape[0]:
                raise ValueError(f"{self.rows_written} rows of heights written, of {self.shape[0]}")
            self.z.close()
            for name, a in {**self.grid, **(points or {})}.items():
                _write_npy(self.zf, name, a)
            self.zf.close()
            return self.buf.getvalue()
        finally:
            self._pool.shutdown()

    def abandon(self) -> None:
        self._pool.shutdown(cancel_futures=True)


def load_result(file: str | os.PathLike | BinaryIO, points_parquet: Path | None = None) -> StoredResult:
    """result.npz, with its points read from points.parquet (beside it, unless given) where it
    keeps none."""
    d = np.load(file, allow_pickle=False)
    band = SimpleNamespace(lower=float(d["band"][0]), upper=float(d["band"][1]))
    stride = int(d["stride"]) if "stride" in d else 1  # a raster's block (1: every grid point)
    params = SimpleNamespace(
        band=band, grid_step=float(d["grid_step"]), tool_radius=float(d["tool_radius"]), stride=stride
    )
    part = SimpleNamespace(face_ids=d["face_ids"], face_features=d["face_features"])
    xs, ys = d["xs"], d["ys"]
    if "ij" in d:
        points = tuple(d[k] for k in ("ij", "z_nominal", "e", "face", "status", "line"))
    else:
        where = points_parquet or Path(file).parent / "points.parquet"  # type: ignore[arg-type]
        points = points_of_parquet(where, xs, ys, part.face_ids)
    ij, z_nominal, e, face, status, line = points
    return StoredResult(
        xs, ys, d["z_machined"], ij, z_nominal, e, face, status, line, params, part, points_in_parquet="ij" not in d
    )


def points_of_parquet(path: Path, xs: np.ndarray, ys: np.ndarray, face_ids) -> tuple[np.ndarray, ...]:
    """(ij, z_nominal, e, face, status, line) of points.parquet's rows: the grid indices of
    their x and y (the grid's own floats), the face and status numbers of their labels."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    t = pq.read_table(path, columns=["x", "y", "z_nominal", "deviation", "face", "status", "toolpath_line"])
    x, y = t["x"].to_numpy(), t["y"].to_numpy()
    ii, jj = np.searchsorted(xs, x), np.searchsorted(ys, y)
    on_grid = (ii < len(xs)) & (jj < len(ys))
    if not (on_grid.all() and np.array_equal(xs[ii], x) and np.array_equal(ys[jj], y)):
        raise ValueError(f"{path.name} does not lie on result.npz's grid")

    def numbers(column: str, labels) -> np.ndarray:
        names = pa.array([str(v) for v in labels], pa.string())
        at = pc.index_in(t[column].cast(pa.string()), value_set=names)
        return pc.fill_null(at, -1).to_numpy().astype(np.int64)

    e = t["deviation"].to_numpy()  # nulls (not evaluated) come back as NaN
    return (
        np.column_stack([jj, ii]).astype(np.int64),
        t["z_nominal"].to_numpy(),
        e.astype(np.float64, copy=False),
        numbers("face", face_ids),
        numbers("status", STATUSES).astype(np.int8),
        t["toolpath_line"].to_numpy().astype(np.int64, copy=False),
    )
