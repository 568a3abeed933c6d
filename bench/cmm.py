"""The machining-process link over the whole part: a probe plan of 2,000 points from technique
a's finishing path (bench/checking.py's, step-over 0.5 mm), then its measurement report (the
virtual CMM's results with a thermal drift and 2 µm noise, read back from DMIS, the three-way
split). Prints each stage's time, the plan's counts, and, as a reference run in the same
process, the exact projection of the same number of points (the plan and the split are
mostly projections and sphere-traced distances).

Goal on the 2-core machine: the plan and the measurement report each in at most 2 s (warm:
numba compiled and the part built before the clock starts).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

from bench.checking import R, finishing_path
from service.check.run import segments_of
from service.cmm.dmis import read_program, write_program
from service.cmm.maps import points_csv
from service.cmm.measure import machine_error, read_measurements, surface_points, three_way, virtual_cmm, write_results
from service.cmm.params import PlanParams
from service.cmm.plan import plan_json, probe_plan
from service.cmm.simulated import simulated_deviation
from service.geometry.nominal import nominal_part

TARGET = 2000


def timed(fn, *args, **kw):
    t = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t


def main() -> None:
    part = nominal_part()
    path = finishing_path(part)
    print(f"technique a, whole part: {len(path):,} CL points, R {R} mm")
    params = PlanParams(spacing=1.9, max_points=TARGET)
    # warm-up on a window: numba compiles, the kernels load
    probe_plan(part, path, R, PlanParams(spacing=40, max_points=50))

    plan, t_plan = timed(probe_plan, part, path, R, params)
    body = plan_json(plan)
    program, t_dmis = timed(write_program, plan, "bench")
    read_program(program)
    print(
        f"plan: {len(plan.points):,} points ({len(plan.left_out)} left out) of {plan.candidates:,} candidate CL "
        f"points in {t_plan:.2f} s (+ DMIS written in {t_dmis:.2f} s)"
    )
    for name, t in plan.info.get("timings", {}).items():
        print(f"  {name:<14} {t:6.2f} s")

    # the part as milled: the simulated surface plus a thermal drift, 2 µm noise; as DMIS
    P = np.array([q.P for q in plan.points])
    n = np.array([q.n for q in plan.points])
    a, b, _, _ = segments_of(path, R)
    e_s = simulated_deviation(P, n, a, b, R)
    ok = np.isfinite(e_s)
    M = virtual_cmm(P, n, np.where(ok, e_s, 0), machine_error("thermal", 0.02, P, n), 0.002, seed=1)
    labels = [q.label for q, k in zip(plan.points, ok, strict=True) if k]
    results = write_results(labels, M[ok], n[ok], "bench")

    def measurement():
        measured = read_measurements(results, {q["label"] for q in body["points"]})
        Pd = {q["label"]: np.array(q["P"]) for q in body["points"]}
        nd = {q["label"]: np.array(q["n"]) for q in body["points"]}
        surface = surface_points(measured, Pd, nd, params.tip_diameter / 2, "surface")
        rep = three_way(part, body, surface, path, R, (-0.01, 0.02), 0.01)
        points_csv(rep)
        return rep

    rep, t_meas = timed(measurement)
    m = np.array([p["machine_error"] for p in rep["points"]])
    truth = machine_error("thermal", 0.02, P, n)[ok]
    print(
        f"measurement report: {len(rep['points']):,} points in {t_meas:.2f} s "
        f"(machine error recovered with rms residual {np.sqrt(np.mean((m - truth) ** 2)) * 1000:.2f} µm, σ = 2 µm)"
    )
    feats = np.array([p["feature"] for p in rep["points"]])
    worst = max((np.sqrt(np.mean((m - truth)[feats == f] ** 2)), f) for f in set(feats.tolist()))
    print(f"  worst feature's rms residual: {worst[0] * 1000:.2f} µm ({worst[1]}); goal <= 1.5 σ = 3 µm")
    _, t_es = timed(simulated_deviation, P, n, a, b, R)
    _, t_proj = timed(part.projector.project, M)
    print(f"  of which e_s along the normals: {t_es:.2f} s; e_m (projection): {t_proj:.3f} s")
    print(
        f"reference: the exact projection of {len(P):,} points in {t_proj:.3f} s; "
        f"plan / projection = {t_plan / t_proj:.0f}, measurement / projection = {t_meas / t_proj:.0f}"
    )
    verdict = {True: "met", False: "NOT met"}
    print(f"goal: plan <= 2 s ({verdict[t_plan <= 2]}), measurement <= 2 s ({verdict[t_meas <= 2]})")


if __name__ == "__main__":
    main()
