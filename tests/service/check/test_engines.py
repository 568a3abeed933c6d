"""Tiles on a real Dask distributed cluster (worker processes): the same check bit for bit as
here, a worker killed in the middle of a check (its tiles run again elsewhere), a scheduler
that cannot be reached (EngineError naming it); a report merged by a task of the cluster
(the same report, points and raster as here), and that task's worker killed mid-merge."""

import json
import os
import signal
import threading
import time

import pyarrow.parquet as pq
import pytest

from service.check.certify import report_bytes
from service.check.engines import DaskTiles
from service.check.params import CheckParams
from service.check.report import summarize
from service.check.run import run_check
from service.check.stream import stream_check
from service.errors import EngineError
from tests.helpers.checks import assert_same_check
from tests.helpers.toolpaths import part_paths

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.xdist_group("whole-part")


@pytest.fixture(scope="module")
def cluster():
    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    yield c
    c.close()


@pytest.mark.parametrize("name", ["ball", "tool changes"])
def test_a_check_on_dask_is_the_local_one_bit_for_bit(part, cluster, untiled, name, tmp_path):
    engine = DaskTiles(cluster.scheduler_address, cache_dir=tmp_path / "nominal")
    try:
        res = run_check(part_paths()[name], CheckParams(5.0, grid_step=1.0), part, tile_points=40 * 40, engine=engine)
    finally:
        engine.close()
    assert_same_check(res, untiled[name])
    assert (
        res.timings["projection"] > 0 and res.counters["projected_points"] == untiled[name].counters["projected_points"]
    )


def test_a_worker_killed_mid_check_and_the_check_completes(part, cluster, untiled):
    engine = DaskTiles(cluster.scheduler_address)
    pids = [w.process.pid for w in cluster.workers.values()]
    seen = []

    def progress(fraction, stage):
        seen.append(fraction)

    def kill_one():
        t0 = time.time()
        while len(seen) < 5 and time.time() - t0 < 300:  # a few tiles done: the rest in flight
            time.sleep(0.05)
        os.kill(pids[0], signal.SIGKILL)

    killer = threading.Thread(target=kill_one)
    killer.start()
    try:
        res = run_check(
            part_paths()["ball"], CheckParams(5.0, grid_step=1.0), part, tile_points=20 * 20, engine=engine,
            progress=progress,
        )  # fmt: skip
    finally:
        killer.join()
        engine.close()
    with pytest.raises(ProcessLookupError):
        os.kill(pids[0], 0)  # it did die
    ref = run_check(part_paths()["ball"], CheckParams(5.0, grid_step=1.0), part, tile_points=20 * 20)
    assert_same_check(res, ref)
    assert_same_check(res, untiled["ball"])


def test_a_scheduler_that_cannot_be_reached_is_an_engine_error(part):
    engine = DaskTiles("tcp://127.0.0.1:9", connect_timeout_s=2)
    with pytest.raises(EngineError, match="cannot be reached"):
        run_check(part_paths()["ball"], CheckParams(5.0, grid_step=2.0), part, engine=engine)


def _streamed(path, folder, part, **how):
    """A streamed report in `folder`: its JSON, points.parquet's table and result.npz's bytes
    (points.parquet's own bytes vary from run to run in one process: how pyarrow encodes the
    label columns' dictionaries)."""
    folder.mkdir()
    res = stream_check(
        path, CheckParams(5.0, grid_step=1.0), folder / "points.parquet", part, tile_points=20 * 20, **how
    )
    rep = summarize(res, "r")
    rep.pop("timings")
    for name, data in report_bytes(res, rep).items():
        (folder / name).write_bytes(data)
    if res.raster_file is not None:
        res.raster_file.replace(folder / "result.npz")
    return (
        json.dumps(rep, sort_keys=True),
        pq.read_table(folder / "points.parquet"),
        (folder / "result.npz").read_bytes(),
    )


@pytest.mark.parametrize("name", ["ball", "tool changes"])
def test_a_report_merged_on_the_cluster_is_the_local_one(part, cluster, name, tmp_path):
    engine = DaskTiles(cluster.scheduler_address, cache_dir=tmp_path / "nominal")
    try:
        there = _streamed(part_paths()[name], tmp_path / "dask", part, engine=engine)
    finally:
        engine.close()
    here = _streamed(part_paths()[name], tmp_path / "here", part)
    assert there[0] == here[0] and there[1].equals(here[1]) and there[2] == here[2]
    assert sorted(p.name for p in (tmp_path / "dask").iterdir()) == ["points.parquet", "report.json", "result.npz"]


def test_the_merges_worker_killed_and_the_report_completes(part, cluster, tmp_path):
    """The worker that runs the merge task killed after a few tiles: the merge starts again on
    the other worker (the tiles' results are kept until it ends) and writes the same report."""
    engine = DaskTiles(cluster.scheduler_address)
    seen, killed = [], []

    def progress(fraction, stage):
        seen.append(fraction)

    def kill_the_merge():
        client = engine.client()
        t0 = time.time()
        while time.time() - t0 < 300 and not killed:
            if len(seen) >= 5:  # a few tiles done (and taken by the merge): the rest in flight
                for address, keys in client.processing().items():
                    if any(str(k).startswith("merge_task") for k in keys):
                        worker = next(w for w in cluster.workers.values() if w.worker_address == address)
                        os.kill(worker.process.pid, signal.SIGKILL)
                        killed.append(worker.process.pid)
                        return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_the_merge)
    killer.start()
    try:
        there = _streamed(part_paths()["ball"], tmp_path / "dask", part, engine=engine, progress=progress)
    finally:
        killer.join()
        engine.close()
    assert killed, "the merge's worker was not seen"
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    here = _streamed(part_paths()["ball"], tmp_path / "here", part)
    assert there[0] == here[0] and there[1].equals(here[1]) and there[2] == here[2]


def test_a_merge_that_fails_on_its_own_says_why(part, cluster, tmp_path):
    """The merge task cannot write where it was asked (a folder that is not there): the check
    fails with that error, not as a lost cluster, and leaves no file."""
    engine = DaskTiles(cluster.scheduler_address)
    try:
        with pytest.raises(FileNotFoundError):
            stream_check(
                part_paths()["ball"], CheckParams(5.0, grid_step=2.0), tmp_path / "gone" / "points.parquet", part,
                engine=engine,
            )  # fmt: skip
    finally:
        engine.close()
    assert not list(tmp_path.rglob("*"))


def test_a_merge_nobody_wants_any_more_stops(part, cluster, tmp_path):
    """The API process's connection lost mid-report (its client closed, as when the process
    is killed or its job cancelled): the merge task stops (its tiles are cancelled with the
    client that wanted them) instead of running the report to its end, and writes nothing
    more — no thread of a worker left waiting in it either."""
    engine = DaskTiles(cluster.scheduler_address)
    seen, failed = [], []

    def progress(fraction, stage):
        seen.append(fraction)

    def run():
        try:
            stream_check(
                part_paths()["ball"], CheckParams(5.0, grid_step=0.5), tmp_path / "points.parquet", part,
                tile_points=10 * 201, engine=engine, progress=progress,
            )  # fmt: skip
        except Exception as exc:  # noqa: BLE001 — what the API side saw: the check did not end
            failed.append(exc)

    check = threading.Thread(target=run)
    check.start()
    t0 = time.time()
    while len(seen) < 5 and time.time() - t0 < 300:
        time.sleep(0.01)
    engine.close()  # the API process gone
    check.join(60)
    assert failed and not check.is_alive()
    with distributed.Client(cluster.scheduler_address) as watcher:
        t0 = time.time()
        while time.time() - t0 < 60 and any(
            str(k).startswith("merge_task") for ks in watcher.processing().values() for k in ks
        ):
            time.sleep(0.1)
        busy = [k for ks in watcher.processing().values() for k in ks]
    assert not any(str(k).startswith("merge_task") for k in busy)
    time.sleep(1.0)
    assert not list(tmp_path.iterdir())  # no half-written file, no result.npz written after the API left

    def threads_in_the_merge():
        import sys
        import traceback

        frames = sys._current_frames().values()
        return sum(any(f.name == "merge_task" for f in traceback.extract_stack(fr)) for fr in frames)

    # the merge's seceded thread unwinds after the scheduler forgot its task: it must end,
    # which under load may take a moment, not hang there
    with distributed.Client(cluster.scheduler_address) as watcher:
        t0 = time.time()
        while (left := sum(watcher.run(threads_in_the_merge).values())) and time.time() - t0 < 60:
            time.sleep(0.2)
    assert left == 0, f"{left} worker thread(s) still in merge_task 60 s after it was cancelled"
