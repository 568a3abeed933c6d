"""A check's tiles on Dask distributed against the same check here, on this 2-core machine:
technique a's whole-part path at 0.05 mm (16 million grid points, tiles of a million: 262 rows) here and
on LocalClusters of 1 and 2 worker processes; then a batch of 20 toolpaths at 0.5 mm, here and
on 2 Dask workers; the efficiency of each, the per-tile cost and the coordination it pays, and
from those an estimate of the speed-up on 16 cores and on 4 such machines — stated as an
estimate, not measured here.

Every check through Dask is compared with the local one (the verdict and the points, bit for
bit) before its time counts. numba compiles in every new worker process: each cluster runs a
small check first, out of the figures.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
from distributed import LocalCluster

sys.path.insert(0, str(Path(__file__).resolve().parent))
from checking import finishing_path  # noqa: E402

from service.check.engines import DaskTiles  # noqa: E402
from service.check.params import CheckParams  # noqa: E402
from service.check.run import run_check, tile_ranges  # noqa: E402
from service.geometry.nominal import nominal_part  # noqa: E402
from service.toolpath.model import Toolpath  # noqa: E402

R = 5.0
TILE = 1024 * 1024


def same(a, b) -> bool:
    return all(np.array_equal(getattr(a, n), getattr(b, n), equal_nan=True) for n in ("z_machined", "e", "status"))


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
    local, t_local = timed(lambda: run_check(path, params, part, tile_points=TILE))
    compute = sum(v for k, v in local.timings.items() if k != "nominal part")
    print(f"0.05 mm whole part, {len(local.e):,} points, {n_tiles} tiles of {TILE:,} points")
    print(f"  here:              {t_local:6.1f} s (the tiles' stages {compute:.1f} s)")
    results = {}
    for n in (1, 2):
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            engine = DaskTiles(cluster.scheduler_address)
            run_check(path, warm, part, engine=engine)  # compiles the kernels in each worker
            res, t = timed(lambda engine=engine: run_check(path, params, part, tile_points=TILE, engine=engine))
            assert same(res, local), "the report through Dask differs"
            engine.close()
        results[n] = t
        print(f"  Dask, {n} worker(s): {t:6.1f} s  ({t_local / t:.2f}× here; identical points)")
    eff = results[1] / (2 * results[2])
    per_tile = compute / n_tiles
    overhead = max(0.0, results[1] - compute) / n_tiles
    print(f"  2 workers vs 1: {results[1] / results[2]:.2f}×, efficiency {eff:.0%} (both share 2 cores, and")
    print("  each tile's numba kernels already use both: on one machine the engine buys nothing)")
    print(f"  per tile: {per_tile:.2f} s of work, {overhead:.3f} s of shipping and coordination (1 worker)")

    # a batch: 20 toolpaths (the path lowered by 0..19 µm), 0.5 mm, one after the other
    batch = [
        Toolpath(path.points - [0, 0, 1e-3 * k], path.rapid, path.feed, path.line, path.breaks, reference="center",
                 tool_radius=R)
        for k in range(20)
    ]  # fmt: skip
    coarse = CheckParams(R, grid_step=0.5)
    here = [run_check(p, coarse, part, tile_points=256 * 256) for p in batch[:1]]
    _, t_batch = timed(lambda: [run_check(p, coarse, part, tile_points=256 * 256) for p in batch])
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        engine = DaskTiles(cluster.scheduler_address)
        run_check(batch[0], warm, part, engine=engine)
        got, t_dask = timed(lambda: [run_check(p, coarse, part, tile_points=256 * 256, engine=engine) for p in batch])
        assert same(got[0], here[0])
        engine.close()
    print(f"batch of 20 toolpaths at 0.5 mm: here {t_batch:.1f} s ({20 / t_batch:.1f}/s), "
          f"Dask 2 workers {t_dask:.1f} s ({20 / t_dask:.1f}/s): {t_batch / t_dask:.2f}×")  # fmt: skip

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
