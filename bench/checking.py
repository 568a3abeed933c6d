"""The checking means over the whole test part: technique a's finishing path (zig-zag along X,
step-over 0.5 mm, CL points from the drop-cutter against the exact faces, spaced to the
chordal deviation Mt = 0.01 mm), checked at grid steps 0.5, 0.2 and 0.1 mm. Prints time and
peak memory of each stage, Z-buffer pairs per second, projected points per second, and the
ratio of the fast projection to OpenCascade's BRepExtrema_DistShapeShape measured in the
same run on the same machined points.

Goals on the 2-core machine: projection >= 1,000,000 points/s, Z-buffer >= 150 million
pairs/s, the whole report at 0.1 mm in under 5 s (#14; 15 s in session 7, 11 s cached at the
start of session 10, 4.4-5.9 s cached in session 12), and memory set by the tile, not by
the grid: 0.02 mm (some 100 million grid points) within 3 GiB. Each report is what a worker does: the check streamed to
points.parquet (service.check.stream), its JSON, result.npz (the maps' raster); then the
derived files (maps, renders, 3D view) apart. OpenCascade's rate, printed beside, tells how
loaded the shared machine was during the run. The
0.1 mm report is run again with the nominal heights cached (a second report of the grid).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
from OCP.BRepExtrema import BRepExtrema_DistShapeShape
from OCP.gp import gp_Pnt

from service.check.certify import report_bytes
from service.check.derived import ensure_file
from service.check.params import CheckLimits, CheckParams
from service.check.report import summarize
from service.check.run import peak_rss, run_check
from service.check.stream import stream_check
from service.geometry.nominal import nominal_part
from service.toolpath.generate.files import generate
from service.toolpath.generate.params import GenerateParams
from service.toolpath.model import Toolpath

R = 5.0
PATH = GenerateParams(technique="a", tool_radius=R, step_over=0.5, reference="center")
CACHE = Path(__file__).parent / "out" / "technique-a-R5-s0.5.npz"


def finishing_path(part) -> Toolpath:
    """Technique a's path, generated once and kept (its generation is bench/dropcutter.py's
    business, not what is measured here)."""
    if not CACHE.exists():
        t = time.perf_counter()
        tp = generate(part, PATH)
        print(f"(generated technique a's path once: {len(tp):,} CL points in {time.perf_counter() - t:.1f} s)")
        CACHE.parent.mkdir(exist_ok=True)
        np.savez(CACHE, points=tp.points, rapid=tp.rapid, feed=tp.feed, breaks=tp.breaks)
    d = np.load(CACHE)
    n = len(d["points"])
    return Toolpath(
        d["points"],
        d["rapid"],
        d["feed"],
        np.arange(1, n + 1),
        d["breaks"],
        reference="center",
        tool_radius=R,
        source_format="millcert.technique_a",
    )


def occ_points_per_second(part, pts: np.ndarray) -> float:
    t = time.perf_counter()
    for q in pts:
        v = BRepBuilderAPI_MakeVertex(gp_Pnt(*q)).Vertex()
        d = BRepExtrema_DistShapeShape(v, part.part.shape)
        d.Value()
    return len(pts) / (time.perf_counter() - t)


def main(steps=(0.5, 0.2, 0.1, 0.05, 0.02)) -> None:
    import tempfile

    t = time.perf_counter()
    part = nominal_part()
    print(f"nominal part (B-rep, face descriptions, rasters): {time.perf_counter() - t:.2f} s")
    path = finishing_path(part)
    # warm-up: numba compiles (or loads its cache) outside the measured runs
    run_check(path, CheckParams(R, grid_step=2.0, window=(0, 0, 20, 20)), part)
    print(f"path: {len(path):,} CL points; machine: 2 cores; stages timed after warm-up\n")
    occ_rate = None
    limits = CheckLimits(max_grid_points=10**9)
    for g in steps:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            peak_rss(reset=True)
            t = time.perf_counter()
            res = stream_check(
                path, CheckParams(R, grid_step=g), folder / "points.parquet", part, limits=limits, measure_memory=True
            )
            rep = summarize(res)
            for name, data in report_bytes(res, rep).items():
                (folder / name).write_bytes(data)
            total = time.perf_counter() - t
            peak = peak_rss(reset=True) / 2**30
            t = time.perf_counter()
            for name in ("map.png", "render.png", "render-features.png", "view.json"):
                ensure_file(folder, name)
            files = time.perf_counter() - t
            files_peak = peak_rss() / 2**30
            parquet_mb = (folder / "points.parquet").stat().st_size / 2**20
            if occ_rate is None:  # 100 machined points, for OpenCascade's rate
                r = res.stored_raster()
                sample = np.column_stack([r.xs[r.ij[:, 1]], r.ys[r.ij[:, 0]], r.z_machined[r.ij[:, 0], r.ij[:, 1]]])
                sample = sample[np.random.default_rng(0).choice(len(sample), 100, replace=False)]
        c, tm = res.counters, res.timings
        n_grid = len(res.xs) * len(res.ys)
        print(
            f"grid step {g} mm: {n_grid:,} grid points, {int(c['projected_points']):,} projected "
            f"({int(c['projected_by_occ'])} finished by OCC), verdict {rep['verdict']}"
        )
        for stage, sec in tm.items():
            mem = c.get(f"peak_rss_bytes:{stage}", 0) / 2**30
            print(f"  {stage:<16} {sec:8.3f} s   peak RSS {mem:5.2f} GiB")
        zb = c["zbuffer_pairs"] / tm["z-buffer"]
        pr = c["projected_points"] / tm["projection"]
        if occ_rate is None:
            occ_rate = occ_points_per_second(part, sample)
        print(f"  z-buffer: {zb / 1e6:8.1f} million pairs/s (goal 150)")
        print(
            f"  projection: {pr:12,.0f} points/s (goal 1,000,000); OpenCascade DistShapeShape "
            f"{occ_rate:,.0f} points/s: ratio {pr / occ_rate:,.0f}x"
        )
        print(
            f"  whole report: {total:.2f} s, peak RSS {peak:.2f} GiB (goals at 0.1 mm: < 5 s; at 0.02 mm: < 3 GiB); "
            f"points.parquet {parquet_mb:,.0f} MiB"
        )
        print(f"  maps, renders, 3D view from its raster: {files:.2f} s, peak RSS {files_peak:.2f} GiB\n")
    if 0.1 in steps:
        cached_rerun(part, path, 0.1)


def cached_rerun(part, path, g: float) -> None:
    """The report at step g twice with one nominal cache: the second reads the heights."""
    import tempfile

    from service.geometry.nominal_cache import NominalCache

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        params = CheckParams(R, grid_step=g)
        stream_check(path, params, folder / "first.parquet", part, cache=NominalCache(folder / "cache"))
        cache = NominalCache(folder / "cache")
        t = time.perf_counter()
        res = stream_check(path, params, folder / "points.parquet", part, cache=cache)
        rep = summarize(res)
        for name, data in report_bytes(res, rep).items():
            (folder / name).write_bytes(data)
        total = time.perf_counter() - t
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in res.timings.items() if k != "nominal part")
    print(
        f"grid step {g} mm again, nominal heights and the tool's reach of them from the cache "
        f"({cache.hits} tile(s), {cache.reach_hits} reach grid(s) read):"
    )
    print(f"  whole report: {total:.2f} s ({stages})")


if __name__ == "__main__":
    main(tuple(float(a) for a in sys.argv[1:]) or (0.5, 0.2, 0.1, 0.05, 0.02))
