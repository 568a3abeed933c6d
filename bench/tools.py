"""The Z-buffer of every cutter over the whole part: technique a's finishing path (bench/
checking.py's, its CL points as tool tips) checked at 0.1 mm with a ball — through the ball
kernel and through the general one — then with a flat end, a bull-nose and a tapered ball of
the same cutting radius on the same tips. The paths are the ball's, so the other tools gouge
and leave material where the ball would not: what is measured is the kernels' cost, stage by
stage, as a ratio to the ball's run in the same process.

Then what a user runs: technique a generated with a bull-nose end (D10 r2, its own
drop-cutter, its step-over fitted to the surface: some 400 passes, 63,748 CL points, about
6 minutes to generate) checked at 0.1 mm, against the ball's path, each with its own tool
(the bull-nose's excess judged for reach by its own drop-cutter).

Goal (issue 15): the whole report with a bull-nose path within 1.5x the ball path's time.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import dataclasses

import numpy as np

from bench.checking import R, finishing_path
from service.check.params import CheckParams
from service.check.run import run_check
from service.geometry.nominal import nominal_part
from service.toolpath.cutters import Tool, tool_from_json
from service.toolpath.generate.files import generate
from service.toolpath.generate.params import GenerateParams

TOOLS = {
    "flat D10": Tool("flat", 2 * R),
    "bull D10 r2": Tool("bull", 2 * R, corner_radius=2.0),
    "tapered r1 5° (R 5 at L 45)": None,  # made below with the flute length that gives R
}


def tapered_of_radius(radius: float) -> Tool:
    import math

    a = math.radians(5.0)
    rt = 1.0
    rho_t, h_t = rt * math.cos(a), rt * (1 - math.sin(a))
    length = h_t + (radius - rho_t) / math.tan(a)
    return tool_from_json({"shape": "tapered", "tip_radius": rt, "taper_angle": 5.0, "flute_length": length})


def main() -> None:
    part = nominal_part()
    path = finishing_path(part)  # ball centres
    tips = dataclasses.replace(path, points=path.points - np.array([0, 0, R]), reference="tip")
    TOOLS["tapered r1 5° (R 5 at L 45)"] = tapered_of_radius(R)
    params = CheckParams(R, grid_step=0.1)
    # warm-up: every kernel compiled, the part's caches filled, on a window
    small = dataclasses.replace(params, window=(10, 10, 30, 30))
    run_check(path, small, part)
    for tool in TOOLS.values():
        assert tool is not None
        run_check(dataclasses.replace(tips, tools=[tool], tool=np.zeros(len(tips), np.int64)), small, part)

    def timed(p):
        t = time.perf_counter()
        res = run_check(p, params, part)
        return time.perf_counter() - t, res

    t_ball, res_ball = timed(path)
    print(
        f"technique a, whole part, {len(path):,} CL points, grid 0.1 mm "
        f"({len(res_ball.xs) * len(res_ball.ys):,} points)"
    )
    print(f"{'tool':<30} {'report s':>9} {'ratio':>6} {'z-buffer s':>11} {'pairs/s (M)':>12} {'in band %':>10}")

    def row(name, t, res):
        zb = res.timings["z-buffer"]
        rate = res.counters["zbuffer_pairs"] / zb / 1e6
        share = 100 * float(np.mean(res.status == 0))
        print(f"{name:<30} {t:9.2f} {t / t_ball:6.2f} {zb:11.2f} {rate:12.0f} {share:10.1f}")

    row("ball (ball kernel)", t_ball, res_ball)
    for name, tool in TOOLS.items():
        p = dataclasses.replace(tips, tools=[tool], tool=np.zeros(len(tips), np.int64))
        t, res = timed(p)
        row(name, t, res)
    print("(the ball's path with the other tools: the kernels' cost on the same segments)")
    t = time.perf_counter()
    bull_path = generate(part, GenerateParams(tool_shape="bull", corner_radius=2.0, tool_radius=R, reference="tip"))
    t_gen = time.perf_counter() - t
    t_bull, res_bull = timed(bull_path)
    print(f"\ntechnique a with a bull-nose D10 r2: {len(bull_path):,} CL points (generated in {t_gen:.1f} s)")
    row("bull-nose path, its own tool", t_bull, res_bull)
    print(
        f"{'':<30} reachability {res_bull.timings['reachability']:.2f} s for "
        f"{int(res_bull.counters['reachability_checks']):,} excess points (the ball path's: "
        f"{res_ball.timings['reachability']:.2f} s)"
    )
    print("goal: the bull-nose path's report within 1.5x the ball path's (the ratio column)")


if __name__ == "__main__":
    main()
