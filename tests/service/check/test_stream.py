"""A report written as its tiles come (service.check.stream) is the report of the whole check
in memory: the same JSON bit for bit, the same points in points.parquet, the same collisions of
a holder; its raster is every point up to its size and each block's worst point past it; the
statistics gathered chunk by chunk are those of all the points at once."""

import csv
import io
import json
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from service.check.certify import report_bytes
from service.check.params import CheckParams
from service.check.report import summarize
from service.check.run import run_check, tile_ranges
from service.check.stored import load_result, save_result, write_points_csv, write_points_parquet
from service.check.stream import stream_check
from service.check.tally import Chunk, Tally, tally_reference
from service.check.view import choose_reference
from service.toolpath.cutters import tool_from_json
from service.toolpath.model import Toolpath
from tests.helpers.toolpaths import part_paths, part_zigzag

PARAMS = CheckParams(5.0, grid_step=1.0)  # the shared baselines' (conftest.WHOLE)
HOLDER = [{"diameter": 30, "length": 20}]


def with_holders() -> Toolpath:
    """Passes 1.5 mm below the block top with a 30 mm holder 0.5 and 1.1 mm above the tip: it
    enters the block top beside every pass (the pieces' deepest cut across tiles)."""
    pts = part_zigzag(-1.5, step=11.0)
    n = len(pts)
    tools = [
        tool_from_json({"shape": "flat", "diameter": 10, "flute_length": 0.4, "stickout": 0.5, "holder": HOLDER}),
        tool_from_json({"shape": "bull", "diameter": 8, "corner_radius": 1, "flute_length": 1, "stickout": 1.1,
                        "holder": HOLDER}),
    ]  # fmt: skip
    return Toolpath(
        pts, np.zeros(n, bool), np.full(n, 800.0), np.arange(1, n + 1), np.zeros(n, bool), reference="tip",
        tools=tools, tool=(np.arange(n) >= n // 2).astype(np.int64),
    )  # fmt: skip


def all_paths() -> dict[str, Toolpath]:
    return {**part_paths(), "holders": with_holders()}


pytestmark = pytest.mark.xdist_group("whole-part")


@pytest.fixture(scope="module")
def whole(part, untiled):
    """The untiled checks of every path: the shared ones (conftest), and the holders' here."""
    return {**untiled, "holders": run_check(with_holders(), PARAMS, part, tile_points=10**9)}


def decoded(file) -> pa.Table:
    """A points file's table with its labels decoded (each row group has its dictionaries)."""
    t = pq.read_table(file)
    for name in ("face", "feature", "status"):
        t = t.set_column(t.schema.get_field_index(name), name, t[name].cast(pa.string()))
    return t


def report_json(res) -> str:
    rep = summarize(res, "r")
    rep.pop("timings")
    return json.dumps(rep, sort_keys=True)


def test_a_holders_collisions_are_the_same_in_tiles(part, whole):
    ref = whole["holders"]
    assert len(ref.collisions) > 10
    tiled = run_check(with_holders(), PARAMS, part, tile_points=3 * len(ref.xs))
    assert tiled.collisions == ref.collisions


@pytest.mark.parametrize("name", ["ball", "tool changes", "holders"])
@pytest.mark.parametrize("rows", [3, 40])
def test_a_streamed_report_is_the_whole_checks(part, whole, tmp_path, name, rows):
    ref = whole[name]
    nx = len(ref.xs)
    assert len(tile_ranges(len(ref.ys), nx, rows * nx)) > 4
    got = stream_check(all_paths()[name], PARAMS, tmp_path / "points.parquet", part, tile_points=rows * nx)
    assert report_json(got) == report_json(ref)
    write_points_parquet(ref, tmp_path / "whole.parquet")
    assert decoded(tmp_path / "points.parquet").equals(decoded(tmp_path / "whole.parquet"))
    # up to its size the raster is every point: result.npz (its points points.parquet's rows)
    # as the whole check's
    r = got.stored_raster()
    for field in ("xs", "ys", "z_machined", "ij", "z_nominal", "e", "face", "status", "line"):
        a, b = np.asarray(getattr(r, field)), np.asarray(getattr(ref, field))
        assert a.shape == b.shape and np.array_equal(a, b.astype(a.dtype), equal_nan=True), field
    assert r.params.grid_step == ref.params.grid_step
    assert not list(tmp_path.glob(".*"))  # no file of the writer's left


def test_a_stored_raster_reads_its_points_back_from_points_parquet(part, whole, tmp_path):
    ref = whole["tool changes"]
    got = stream_check(
        all_paths()["tool changes"], PARAMS, tmp_path / "points.parquet", part, tile_points=7 * len(ref.xs)
    )
    (tmp_path / "result.npz").write_bytes(report_bytes(got, summarize(got, "r"))["result.npz"])
    assert set(np.load(tmp_path / "result.npz")) >= {"xs", "ys", "z_machined"}
    assert "e" not in np.load(tmp_path / "result.npz")  # the points are not written twice
    stored = load_result(tmp_path / "result.npz")
    assert stored.points_in_parquet
    for field in ("xs", "ys", "z_machined", "ij", "z_nominal", "e", "face", "status", "line"):
        a, b = np.asarray(getattr(stored, field)), np.asarray(getattr(ref, field))
        assert a.shape == b.shape and np.array_equal(a, b.astype(a.dtype), equal_nan=True), field
    # a raster of blocks keeps its cells itself, and a whole check's result.npz every point
    blocks = stream_check(part_paths()["ball"], PARAMS, tmp_path / "b.parquet", part, raster_points=len(ref.xs) * 4)
    (tmp_path / "blocks.npz").write_bytes(blocks.raster_npz)
    assert not load_result(tmp_path / "blocks.npz").points_in_parquet
    save_result(ref, tmp_path / "whole.npz")
    assert "e" in np.load(tmp_path / "whole.npz")


def test_past_its_size_the_raster_keeps_each_blocks_worst_point(part, whole, tmp_path):
    ref = whole["ball"]
    ny, nx = len(ref.ys), len(ref.xs)
    budget = (nx * ny) // 20  # a block of 5 × 5
    runs = [
        stream_check(
            part_paths()["ball"], PARAMS, tmp_path / f"p{t}.parquet", part, tile_points=t, raster_points=budget
        )
        for t in (7 * nx, 10**9)
    ]
    f = 5
    assert math.ceil(nx / f) * math.ceil(ny / f) <= budget
    r = runs[0].stored_raster()
    assert r.params.grid_step == 5.0 and np.array_equal(r.xs, ref.xs[::f]) and np.array_equal(r.ys, ref.ys[::f])
    assert np.array_equal(r.z_machined, ref.z_machined[::f, ::f])
    chosen, mx, my = choose_reference(ref, f)
    have = chosen >= 0
    cells = np.nonzero(have)[0]
    assert np.array_equal(r.ij, np.column_stack([cells // mx, cells % mx]))
    for field in ("z_nominal", "e", "face", "status", "line"):
        assert np.array_equal(getattr(r, field), getattr(ref, field)[chosen[have]], equal_nan=True), field
    other = runs[1].stored_raster()  # tiles of other heights: the same raster
    for field in ("ij", "e", "status", "z_machined"):
        assert np.array_equal(getattr(other, field), getattr(r, field), equal_nan=True)


def test_points_csv_is_points_parquet_in_text(part, whole, tmp_path):
    ref = whole["tool changes"]
    write_points_parquet(ref, tmp_path / "p.parquet")
    out = io.StringIO()
    write_points_csv(tmp_path / "p.parquet", out)
    rows = list(csv.DictReader(io.StringIO(out.getvalue())))
    assert len(rows) == len(ref.e)
    jj, ii = ref.ij[:, 0], ref.ij[:, 1]
    for k in np.random.default_rng(3).choice(len(rows), 400, replace=False):
        row = rows[k]
        assert row["x"] == f"{ref.xs[ii[k]]:.6f}" and row["y"] == f"{ref.ys[jj[k]]:.6f}"
        assert row["z_machined"] == f"{ref.z_machined[jj[k], ii[k]]:.9f}"
        assert row["z_nominal"] == f"{ref.z_nominal[k]:.9f}"
        e = ref.e[k]
        assert row["deviation"] == ("" if not math.isfinite(e) else f"{e:.9f}")
        face = ref.face[k]
        assert row["face"] == (str(part.face_ids[face]) if face >= 0 else "")
        assert row["feature"] == (str(part.face_features[face]) if face >= 0 else "")
        assert row["status"] == ["in_band", "excess", "gouge", "unreachable", "uncut", "not_checkable"][ref.status[k]]
        assert int(row["toolpath_line"]) == ref.line[k]


def random_points(n: int, n_faces: int, seed: int):
    rng = np.random.default_rng(seed)
    status = rng.integers(0, 6, n)
    e = rng.normal(0.01, 0.05, n) + 3.0  # an offset: a naive sum of squares would lose digits
    e[status >= 4] = np.nan
    face = rng.integers(-1, n_faces, n)
    return e, status, face


def test_the_tally_is_its_slow_twin_and_does_not_depend_on_the_chunks():
    features = np.array(["a", "a", "b", "c", "b", "d", "c"])
    e, status, face = random_points(20_000, len(features), 1)
    ref = tally_reference(features, -0.02, 0.03, e, status, face)
    results = []
    for cuts in ([], [1, 2, 3], sorted(np.random.default_rng(2).choice(20_000, 40, replace=False).tolist())):
        t = Tally(features, -0.02, 0.03)
        bounds = [0, *cuts, len(e)]
        for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
            n = hi - lo
            z = np.zeros(n)
            idx = np.arange(lo, hi)
            t.add(Chunk(idx, idx, z, z, z, z, e[lo:hi], face[lo:hi], status[lo:hi], idx, None))
        results.append(t)
        for g, want in enumerate(ref):
            got = t.stats(g if g < len(ref) - 1 else -1)
            for key, value in want.items():
                if isinstance(value, float):
                    assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-15), (g, key)
                else:
                    assert got[key] == value, (g, key)
    for t in results[1:]:  # bit for bit, whatever the chunks
        assert np.array_equal(t.f, results[0].f) and np.array_equal(t.counts, results[0].counts)
        assert all(np.array_equal(t.worst[k], results[0].worst[k], equal_nan=True) for k in t.worst)
    # the worst points: the 25 largest exceedances, the earlier point first of equals
    over = np.zeros(len(e))
    over[status == 1] = e[status == 1] - 0.03
    over[status == 2] = -0.02 - e[status == 2]
    want = np.argsort(-over, kind="stable")[:25]
    assert np.array_equal(results[0].worst["index"], want[over[want] > 0])


def test_the_worst_points_of_equal_exceedance_come_in_their_order():
    """Deviations of two decimals: hundreds of points tie at each exceedance, and the worst 25
    are the stable order's (the earlier point first), whatever the chunks."""
    features = np.array(["a", "b"])
    e, status, face = random_points(20_000, len(features), 3)
    e = np.round(e - 3.0, 2)
    over = np.zeros(len(e))
    over[status == 1] = e[status == 1] - 0.03
    over[status == 2] = -0.02 - e[status == 2]
    want = np.argsort(-over, kind="stable")[:25]
    assert len(np.unique(over[want])) < 25  # ties among them
    for cuts in ([], [7, 5000, 12_345]):
        t = Tally(features, -0.02, 0.03)
        bounds = [0, *cuts, len(e)]
        for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
            z, idx = np.zeros(hi - lo), np.arange(lo, hi)
            t.add(Chunk(idx, idx, z, z, z, z, e[lo:hi], face[lo:hi], status[lo:hi], idx, None))
        assert np.array_equal(t.worst["index"], want[over[want] > 0])
