"""A report's tiles on Dask distributed against the same report here, on this 2-core machine:
technique a's whole-part path at 0.05 mm (16 million grid points, tiles of a million: 262
rows) here and on LocalClusters of 1 and 2 worker processes — each report as the service
makes it (service.check.stream: points.parquet and result.npz written as the tiles come; on
Dask by the merge task of the cluster); then a batch of 20 toolpaths at 0.5 mm, one report
after the other here, and on 2 Dask workers from 4 threads at once (an API with 4 job
workers); the efficiency of each, the per-tile cost and the coordination it pays, and from
those an estimate of the speed-up on 16 cores and on 4 such machines — stated as an
estimate, not measured here.

Every report through Dask is compared with the local one (its JSON, points.parquet's table
and result.npz) before its time counts. numba compiles in every new worker process: each
cluster runs a small check first, out of the figures.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pyarrow.parquet as pq
from distributed import LocalCluster

sys.path.insert(0, str(Path(__file__).resolve().parent))
from checking import finishing_path  # noqa: E402

from service.check.engines import DaskTiles  # noqa: E402
from service.check.params import CheckParams  # noqa: E402
from service.check.report import summarize  # noqa: E402
from service.check.run import run_check, tile_ranges  # noqa: E402
from service.check.stream import stream_check  # noqa: E402
from service.geometry.nominal import nominal_part  # noqa: E402
from service.toolpath.model import Toolpath  # noqa: E402

R = 5.0
TILE = 1024 * 1024


def report(path, params, folder: Path, **how):
    """A report as a worker makes it, in `folder`: (its timings, what to compare it by: the
    JSON without its timings, points.parquet's table, result.npz's bytes)."""
    folder.mkdir(parents=True, exist_ok=True)
    res = stream_check(path, params, folder / "points.parquet", part_of(params), **how)
    rep = summarize(res)
    rep.pop("timings")
    npz = res.raster_file.read_bytes() if res.raster_file is not None else res.raster_npz
    if res.raster_file is not None:
        res.raster_file.unlink()
    table = pq.read_table(folder / "points.parquet")
    return res.timings, (json.dumps(rep, sort_keys=True, default=float), table, npz)


def same(a, b) -> bool:
    return a[0] == b[0] and a[1].equals(b[1]) and a[2] == b[2]


def part_of(params):
    return nominal_part(params.part)


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main() -> None:
    part = nominal_part()
    path = finishing_path(part)
    warm = CheckParams(R, grid_step=2.0, window=(0, 0, 30, 30))
    run_check(path, warm, part)
    params = CheckParams(R, grid_step=0.05)
    n_tiles = len(tile_ranges(4001, 4001, TILE))
    tmp = Path(tempfile.mkdtemp(prefix="millcert-scale-"))
    try:
        (timings, local), t_local = timed(lambda: report(path, params, tmp / "here", tile_points=TILE))
        compute = sum(v for k, v in timings.items() if k != "nominal part")
        print(f"0.05 mm whole part, {local[1].num_rows:,} points, {n_tiles} tiles of {TILE:,} points")
        print(f"  here:              {t_local:6.1f} s (the tiles' stages {compute:.1f} s)")
        results = {}
        for n in (1, 2):
            with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
                engine = DaskTiles(cluster.scheduler_address)
                run_check(path, warm, part, engine=engine)  # compiles the kernels in each worker
                (_, got), t = timed(
                    lambda engine=engine, n=n: report(path, params, tmp / f"dask{n}", tile_points=TILE, engine=engine)
                )
                assert same(got, local), "the report through Dask differs"
                engine.close()
            results[n] = t
            print(f"  Dask, {n} worker(s): {t:6.1f} s  ({t_local / t:.2f}× here; the same report, points and raster)")
        eff = results[1] / (2 * results[2])
        per_tile = compute / n_tiles
        overhead = max(0.0, results[1] - compute) / n_tiles
        print(f"  2 workers vs 1: {results[1] / results[2]:.2f}×, efficiency {eff:.0%} (both share 2 cores, and")
        print("  each tile's numba kernels already use both: on one machine the engine buys nothing)")
        print(f"  per tile: {per_tile:.2f} s of work, {overhead:.3f} s of shipping, coordination and merge (1 worker)")

        # a batch: 20 toolpaths (the path lowered by 0..19 µm), 0.5 mm
        batch = [
            Toolpath(path.points - [0, 0, 1e-3 * k], path.rapid, path.feed, path.line, path.breaks,
                     reference="center", tool_radius=R)
            for k in range(20)
        ]  # fmt: skip
        coarse = CheckParams(R, grid_step=0.5)
        small = 256 * 256
        here = report(batch[0], coarse, tmp / "b-here", tile_points=small)[1]
        _, t_batch = timed(lambda: [report(p, coarse, tmp / f"b{k}", tile_points=small) for k, p in enumerate(batch)])
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            engine = DaskTiles(cluster.scheduler_address)
            run_check(batch[0], warm, part, engine=engine)
            with ThreadPoolExecutor(4) as pool:  # an API's 4 job workers, each a report at a time
                got, t_dask = timed(
                    lambda: list(
                        pool.map(
                            lambda kp: report(kp[1], coarse, tmp / f"d{kp[0]}", tile_points=small, engine=engine),
                            enumerate(batch),
                        )
                    )
                )
            assert same(got[0][1], here)
            engine.close()
        print(f"batch of 20 toolpaths at 0.5 mm: here, one after the other, {t_batch:.1f} s ({20 / t_batch:.1f}/s); "
              f"Dask 2 workers, 4 at once, {t_dask:.1f} s ({20 / t_dask:.1f}/s): {t_batch / t_dask:.2f}×")  # fmt: skip
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    # an estimate, from the figures above: the tiles' work in core-seconds (here it kept this
    # machine's cores busy), spread over P cores, plus the coordination of each tile and the merge
    here_cores = os.cpu_count() or 1
    work = compute * here_cores
    merge = max(0.0, t_local - compute)
    for cores, label in ((16, "16 cores, one machine"), (4 * here_cores, f"4 such machines ({4 * here_cores} cores)")):
        est = work / cores + overhead * n_tiles / min(cores, n_tiles) + merge
        print(f"  estimate, {label}: {t_local / est:.1f}× here at 0.05 mm (work/P + coordination + the merge)")


if __name__ == "__main__":
    main()
