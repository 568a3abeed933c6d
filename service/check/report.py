"""The report of a check: statistics per face, per feature and overall, the verdict, the
worst points, the points CSV and the maps (paper fig. 10: status map and deviation map)."""

from __future__ import annotations

import csv
import io
import json
import os
import zipfile
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, BinaryIO, TextIO

import numpy as np

from service import __version__
from service.check.render import write_feature_renders, write_render
from service.check.run import STATUSES, CheckResult
from service.check.tally import Chunk, Tally
from service.check.view import view_data


def tally_of(res) -> Tally:
    """The statistics of a check: gathered as its tiles came (a streamed check), or over its
    arrays now, the same way (service.check.tally)."""
    tally = getattr(res, "tally", None)
    if tally is not None:
        return tally
    band = res.params.band
    tally = Tally(res.part.face_features, band.lower, band.upper)
    jj, ii = res.ij[:, 0], res.ij[:, 1]
    tally.add(
        Chunk(jj, ii, res.xs[ii], res.ys[jj], res.z_machined[jj, ii], res.z_nominal, res.e, res.face, res.status,
              res.line, getattr(res, "tool", None))
    )  # fmt: skip
    return tally


def summarize(res, report_id: str | None = None, parameters: dict | None = None) -> dict:
    """The report's JSON (docs/contract.md; api/schemas.py types every field) of a CheckResult
    or a streamed check (service.check.stream)."""
    part = res.part
    band = res.params.band
    tally = tally_of(res)
    n_faces = tally.n_faces
    features = [{"feature": fid, **tally.stats(n_faces + k)} for k, fid in enumerate(tally.feature_ids)]
    faces = [
        {"face": lab.id, "feature": lab.feature, "kind": lab.kind, **tally.stats(k)}
        for k, lab in enumerate(part.part.labels)
    ]
    summary = tally.stats(-1, with_worst=False)
    points = tally.points
    verdict = summary.pop("verdict")
    if verdict == "not_checked":  # the toolpath evidenced nothing: not a certificate
        verdict = "not_certified"
    collisions = list(getattr(res, "collisions", []))
    if collisions:  # the shank or the holder in the part: no certificate, whatever the surface
        verdict = "not_certified"
    failing_features = sorted(
        (f for f in features if f["verdict"] == "not_certified"), key=lambda f: -f["worst_exceedance"]
    )
    failing_faces = sorted((f for f in faces if f["verdict"] == "not_certified"), key=lambda f: -f["worst_exceedance"])
    w = tally.worst
    worst_points = [
        {
            "x": float(w["x"][k]),
            "y": float(w["y"][k]),
            "z_machined": float(w["z_machined"][k]),
            "z_nominal": float(w["z_nominal"][k]),
            "deviation": float(w["e"][k]),
            "exceedance": float(w["over"][k]),
            "face": part.face_ids[w["face"][k]],
            "feature": part.face_features[w["face"][k]],
            "status": STATUSES[w["status"][k]],
            "toolpath_line": int(w["line"][k]),
            "tool": int(w["tool"][k]) if w["tool"][k] >= 0 else None,
        }
        for k in range(len(w.get("over", ())))
    ]
    tools = [
        {"index": i, **t.as_json(), "reachability": part.reach_known(t)}
        for i, t in enumerate(getattr(res, "tools", []))
    ]
    return {
        "id": report_id,
        "status": "done",
        "progress": 1.0,
        "error": None,
        "verdict": verdict,
        "band": {"lower": band.lower, "upper": band.upper, "source": band.source},
        "sign_convention": "deviation e = (M - P) . n with n the outward normal at the nearest nominal point P: "
        "e > 0 is excess (material left), e < 0 is a gouge",
        "parameters": parameters
        if parameters is not None
        else {
            "tool_radius": res.params.tool_radius,
            "grid_step": res.params.grid_step,
            "stock_allowance": res.params.stock_allowance,
            "part": {"tool_radius": res.params.part.tool_radius},
        },
        "software": {"name": "millcert", "version": __version__},
        "grid": {
            "x0": float(res.xs[0]),
            "y0": float(res.ys[0]),
            "step": res.params.grid_step,
            "nx": len(res.xs),
            "ny": len(res.ys),
            "points_on_part": points,
        },
        "toolpath": {"points": res.toolpath_points, "segments": res.toolpath_segments},
        "tools": tools,
        "coverage": {
            "region": list(res.params.window) if res.params.window else None,
            "features": list(res.params.features) if res.params.features else None,
            "points": points,
            "evaluated": summary["evaluated"],
            "uncut": summary["uncut"],
            "not_checkable": summary["not_checkable"],
            "share_evaluated": summary["evaluated"] / points if points else 0.0,
        },
        "summary": summary,
        "failing": {"features": [f["feature"] for f in failing_features], "faces": [f["face"] for f in failing_faces]},
        "worst_points": worst_points,
        "rapid_cuts": res.rapid_cuts,
        "collisions": collisions,
        "features": features,
        "faces": faces,
        "timings": {k: round(v, 4) for k, v in res.timings.items()},
    }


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
                        fid or "",
                        feat or "",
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


DERIVED_FILES = (
    "points.csv",
    "points.parquet",
    "map.png",
    "render.png",
    "render-features.png",
    "view.json",
)  # from result.npz, report.json, points.parquet (a check's own file since the points are streamed)
ON_REQUEST = ("points.csv",)  # made when first asked for (at a fine grid, gigabytes of text)


def make_file(folder: Path, name: str, out: Path) -> None:
    """Write one of DERIVED_FILES of the report stored in `folder` to `out`: points.csv from
    points.parquet (made first from result.npz for a report stored before the points were
    streamed: its result.npz holds every point), the pictures from result.npz."""
    if name == "points.csv":
        write_points_csv(ensure_file(folder, "points.parquet"), out)
        return
    res = load_result(folder / "result.npz")
    if name == "points.parquet":
        write_points_parquet(res, out)
    elif name == "map.png":
        rep = json.loads((folder / "report.json").read_text())
        counts = [rep["summary"][s] for s in STATUSES] if "summary" in rep else None
        write_maps(res, out, f"verdict: {rep.get('verdict', '')}", counts)
    elif name == "render.png":
        write_render(res, out)
    elif name == "render-features.png":
        write_feature_renders(res, out)
    elif name == "view.json":
        verdict = json.loads((folder / "report.json").read_text()).get("verdict", "")
        out.write_text(json.dumps(view_data(res, verdict), separators=(",", ":")))
    else:
        raise KeyError(name)


def ensure_file(folder: Path, name: str) -> Path:
    """points.csv or map.png of a report folder (the command line's), made on first use."""
    target = folder / name
    if target.exists():
        return target
    tmp = folder / f".{name}.{os.getpid()}.tmp"
    make_file(folder, name, tmp)
    os.replace(tmp, target)  # atomic: a concurrent reader sees the whole file or none
    return target


STATUS_COLOURS = {
    "in_band": "#3a9d5d",
    "excess": "#2b6cb0",
    "gouge": "#d62728",
    "unreachable": "#9e9e9e",
    "uncut": "#f2c744",
    "not_checkable": "#8e44ad",
}


def _grids(res: Result):
    ny, nx = len(res.ys), len(res.xs)
    st = np.full((ny, nx), np.nan)
    ev = np.full((ny, nx), np.nan)
    jj, ii = res.ij[:, 0], res.ij[:, 1]
    st[jj, ii] = res.status
    ev[jj, ii] = res.e
    g = res.params.grid_step
    extent = (res.xs[0] - g / 2, res.xs[-1] + g / 2, res.ys[0] - g / 2, res.ys[-1] + g / 2)
    return st, ev, extent


def status_panel(ax, res: Result, title: str = "status of each grid point", counts=None) -> None:
    """The paper's fig. 10: top view coloured by status, with the counts in the legend."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    st, _, extent = _grids(res)
    cmap = ListedColormap([STATUS_COLOURS[s] for s in STATUSES])
    ax.imshow(
        st, origin="lower", extent=extent, cmap=cmap, vmin=-0.5, vmax=len(STATUSES) - 0.5, interpolation="nearest"
    )
    if counts is None:  # the points drawn (a raster's cells: give the report's own counts)
        counts = np.bincount(res.status, minlength=len(STATUSES))
    ax.legend(
        handles=[Patch(color=STATUS_COLOURS[s], label=f"{s} ({counts[k]:,})") for k, s in enumerate(STATUSES)],
        loc="upper center",
        bbox_to_anchor=(0.5, -0.08),
        ncol=3,
        fontsize=8,
        frameon=False,
    )
    ax.set_title(title)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")


def deviation_panel(fig, ax, res: Result, title: str | None = None) -> None:
    """The signed deviation e on a diverging map saturated at the band."""
    from matplotlib.colors import TwoSlopeNorm

    _, ev, extent = _grids(res)
    band = res.params.band
    norm = TwoSlopeNorm(vmin=band.lower, vcenter=0.0, vmax=band.upper)
    im = ax.imshow(
        np.clip(ev, band.lower, band.upper),
        origin="lower",
        extent=extent,
        cmap="RdBu",
        norm=norm,
        interpolation="nearest",
    )
    cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02, extend="both")
    cb.set_label("deviation e (mm): > 0 excess, < 0 gouge; saturated at the band")
    ax.set_title(title or f"deviation, band [{band.lower:g}, {band.upper:g}] mm")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")


def _caption(res: Result) -> str:
    band = res.params.band
    f = getattr(res.params, "stride", 1)
    grid = f"grid step {res.params.grid_step / f:g} mm"
    if f > 1:
        grid += f" (a pixel: the worst of {f} × {f} grid points)"
    return f"{grid}, tool radius {res.params.tool_radius:g} mm, band [{band.lower:g}, {band.upper:g}] mm"


def write_maps(res: Result, path: str | os.PathLike, title: str = "", counts=None) -> None:
    """PNG with the status map and the deviation map (diverging, saturated at the band); the
    legend's counts are `counts` (per status) when given, else those of the points drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _, _, extent = _grids(res)
    aspect = (extent[3] - extent[2]) / max(1e-9, extent[1] - extent[0])
    fig, axes = plt.subplots(1, 2, figsize=(15, 6.8 * min(1.6, max(0.5, aspect)) + 1.2))
    status_panel(axes[0], res, counts=counts)
    deviation_panel(fig, axes[1], res)
    fig.suptitle((title + "  " if title else "") + _caption(res))
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def write_comparison(results: list[tuple[str, Result]], path: str | os.PathLike, title: str = "") -> None:
    """PNG with one column per check (same part, same grid): status maps on top, deviation
    maps below: the paper's fig. 10 for several toolpaths side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(results)
    fig, axes = plt.subplots(2, k, figsize=(7.5 * k, 14.5), squeeze=False)
    for c, (name, res) in enumerate(results):
        status_panel(axes[0, c], res, f"{name}: status")
        deviation_panel(fig, axes[1, c], res, f"{name}: deviation e")
    fig.suptitle((title + "  " if title else "") + _caption(results[0][1]))
    fig.tight_layout()
    fig.savefig(path, dpi=100, format="png")
    plt.close(fig)
