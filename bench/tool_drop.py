"""Drop-cutter speed of the flat and bull-nose end mills: ours on the exact faces against
OpenCAMLib's BatchDropCutter (CylCutter, BullCutter) on the part's STL, on the same points
(a zig-zag over the whole part every `step` mm), in the same run. OpenCAMLib runs in a
subprocess (its BullCutter is known to crash on some meshes); its time is its run() alone,
as ours is our kernel's alone (the numba compile or cache load and the STL's loading are
not measured). Where the heights differ by more than the mesh explains, the exact twin
(`tool_clearance`) says which side is right.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

from cad.export import mesh
from service.geometry.nominal import nominal_part
from service.geometry.tool_drop import tool_clearance
from service.toolpath.tools import Tool

STL_TOL, STL_ANGLE = 0.01, 5.0  # the STL download's defaults
TOOLS = {"CylCutter": Tool("flat", 10.0), "BullCutter": Tool("bull", 10.0, corner_radius=2.0)}
TWIN_CHECKS = 6

OCL = """
import json, sys, time
import numpy as np, opencamlib as ocl
tri = np.load(sys.argv[1]); xs = np.load(sys.argv[2]); ys = np.load(sys.argv[3])
shape, d, r, z_min, threads = sys.argv[4], float(sys.argv[5]), float(sys.argv[6]), float(sys.argv[7]), int(sys.argv[8])
s = ocl.STLSurf()
for t in tri:
    s.addTriangle(ocl.Triangle(*(ocl.Point(*map(float, p)) for p in t)))
cut = ocl.CylCutter(d, 30.0) if shape == "flat" else ocl.BullCutter(d, r, 30.0)
b = ocl.BatchDropCutter(); b.setSTL(s); b.setCutter(cut); b.setThreads(threads)
for x, y in zip(xs, ys):
    b.appendPoint(ocl.CLPoint(float(x), float(y), z_min))
t = time.perf_counter(); b.run(); sec = time.perf_counter() - t
print(json.dumps({"z": [p.z for p in b.getCLPoints()], "seconds": sec}))
"""


def main(step: float = 1.0, threads: int = 2) -> None:
    part = nominal_part()
    x0, y0, z0, x1, y1, _ = part.box
    X, Y = np.meshgrid(np.arange(x0 - 3.5, x1 + 3.5, step), np.arange(y0 - 3.5, y1 + 3.5, step))
    X[1::2] = X[1::2, ::-1]
    xs, ys = X.ravel(), Y.ravel()
    m = mesh(part.part, STL_TOL, STL_ANGLE)
    print(f"{len(xs):,} CL points every {step} mm over the part; STL {len(m.triangles):,} triangles "
          f"({STL_TOL} mm / {STL_ANGLE:g} deg); {threads} threads each")  # fmt: skip
    z_min = z0 - 1.0
    with tempfile.TemporaryDirectory() as tmp:
        files = []
        for name, arr in (("tri", m.vertices[m.triangles]), ("xs", xs), ("ys", ys)):
            files.append(str(Path(tmp) / f"{name}.npy"))
            np.save(files[-1], arr)
        for cutter, tool in TOOLS.items():
            d = part.tool_dropper(tool)
            d.tips(xs[:500], ys[:500])  # compile or load the numba cache: not measured
            t = time.perf_counter()
            drop = d.drop(xs, ys)
            t_ours = time.perf_counter() - t
            ours = drop.z - d.r
            run = subprocess.run(
                [sys.executable, "-c", OCL, *files, tool.shape, str(tool.diameter), str(tool.corner_radius),
                 str(z_min), str(threads)],
                capture_output=True, text=True,
            )  # fmt: skip
            print(f"\n{tool.describe()}: millcert on the exact faces {t_ours:6.2f} s "
                  f"({len(xs) / t_ours:9,.0f} CL points/s)")  # fmt: skip
            if run.returncode != 0:
                print(f"  OpenCAMLib {cutter}: died (exit {run.returncode}) on this mesh: {run.stderr[-200:]}")
                continue
            out = json.loads(run.stdout)
            theirs, t_ocl = np.array(out["z"]), out["seconds"]
            on = np.isfinite(ours) & (theirs > z_min + 1e-6)
            nz = np.clip(np.abs(drop.n[:, 2]), 0.05, 1.0)
            gap = np.where(on, np.abs(theirs - ours) * nz, 0.0)
            far = np.nonzero(gap > 2 * STL_TOL)[0]
            print(f"  OpenCAMLib {cutter} on the STL: {t_ocl:6.2f} s ({len(xs) / t_ocl:9,.0f} CL points/s); "
                  f"ours / theirs speed {t_ocl / t_ours:5.2f}x")  # fmt: skip
            print(f"  height difference along the contact normal: median {np.median(gap[on]):.1e}, "
                  f"p99 {np.quantile(gap[on], 0.99):.1e} mm; {len(far)} points past twice the mesh "
                  f"tolerance")  # fmt: skip
            right = 0
            worst = far[np.argsort(-gap[far])][:TWIN_CHECKS]
            for i in worst:
                mid = (theirs[i] + ours[i]) / 2
                clear = tool_clearance(part.projector, tool, xs[i], ys[i], mid)
                right += (clear >= -1e-11) if theirs[i] > ours[i] else (clear < 0)
            if len(worst):
                print(f"  at the {len(worst)} largest, the exact twin sides with millcert at {right}")


if __name__ == "__main__":
    main(*(float(a) for a in sys.argv[1:2]))
