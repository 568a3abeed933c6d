"""Drop-cutter speed of the flat and bull-nose end mills, a drill and a tapered ball: ours on the
exact faces against OpenCAMLib's BatchDropCutter (CylCutter, BullCutter, ConeCutter,
BallConeCutter) on the part's STL, on the same points
(a zig-zag over the whole part every `step` mm), in the same run, on two meshes: the STL
download's defaults (0.01 mm, 5 deg) and a fine one (0.001 mm, 2 deg) — the one to agree
with to its chordal error; OpenCAMLib's time grows with the triangles under the cutter, ours
does not depend on a mesh. OpenCAMLib runs in a subprocess (its BullCutter is known to crash
on some meshes); its time is its run() alone, as ours is our kernel's alone (the numba
compile or cache load and the STL's loading are not measured). Where the heights differ by
more than the mesh explains, the exact twin (`tool_clearance`) says which side is right.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

from cad.export import mesh
from service.geometry.flat_drop import tool_clearance
from service.geometry.nominal import nominal_part
from service.toolpath.cutters import Tool, tool_from_json

MESHES = (("STL at download defaults", 0.01, 5.0), ("fine STL", 0.001, 2.0))
if "--fine-flat" in sys.argv:  # a look at one case
    MESHES = MESHES[1:]
TOOLS = {
    "CylCutter": Tool("flat", 10.0),
    "BullCutter": Tool("bull", 10.0, corner_radius=2.0),
    "ConeCutter": Tool("drill", 8.0, point_angle=60.0),
    "BallConeCutter": tool_from_json(
        {"shape": "tapered", "tip_radius": 0.5, "taper_angle": 15.0, "flute_length": 12.0}
    ),
}
TWIN_CHECKS = 6

OCL = """
import json, sys, time
import numpy as np, opencamlib as ocl
tri = np.load(sys.argv[1]); xs = np.load(sys.argv[2]); ys = np.load(sys.argv[3])
name, (a, b, c), z_min, threads = sys.argv[4], map(float, sys.argv[5:8]), float(sys.argv[8]), int(sys.argv[9])
s = ocl.STLSurf()
for t in tri:
    s.addTriangle(ocl.Triangle(*(ocl.Point(*map(float, p)) for p in t)))
cut = {"CylCutter": lambda: ocl.CylCutter(a, c), "BullCutter": lambda: ocl.BullCutter(a, b, c),
       "ConeCutter": lambda: ocl.ConeCutter(a, b, c), "BallConeCutter": lambda: ocl.BallConeCutter(a, b, c)}[name]()
b = ocl.BatchDropCutter(); b.setSTL(s); b.setCutter(cut); b.setThreads(threads)
for x, y in zip(xs, ys):
    b.appendPoint(ocl.CLPoint(float(x), float(y), z_min))
t = time.perf_counter(); b.run(); sec = time.perf_counter() - t
print(json.dumps({"z": [p.z for p in b.getCLPoints()], "seconds": sec}))
"""


def _ocl_args(tool: Tool) -> tuple[float, float, float]:
    """The three numbers of OpenCAMLib's cutter for the tool (lengths 30 mm: longer than any
    wall of the part)."""
    if tool.shape == "drill":
        return tool.diameter, math.radians(tool.point_angle / 2), 30.0
    if tool.shape == "tapered":
        return 2 * tool.tip_radius, 2 * tool.rho_max, math.radians(tool.taper_angle)
    return tool.diameter, tool.corner_radius, 30.0


def main(step: float = 1.0, threads: int = 2) -> None:
    part = nominal_part()
    x0, y0, z0, x1, y1, _ = part.box
    X, Y = np.meshgrid(np.arange(x0 - 3.5, x1 + 3.5, step), np.arange(y0 - 3.5, y1 + 3.5, step))
    X[1::2] = X[1::2, ::-1]
    xs, ys = X.ravel(), Y.ravel()
    z_min = z0 - 1.0
    print(f"{len(xs):,} CL points every {step} mm over the part; {threads} threads each")
    ours = {}
    for cutter, tool in TOOLS.items():
        d = part.tool_dropper(tool)
        d.tips(xs[:500], ys[:500])  # compile or load the numba cache: not measured
        t = time.perf_counter()
        drop = d.drop(xs, ys)
        ours[cutter] = (drop, time.perf_counter() - t, d.r)
        print(f"{tool.describe()}: millcert on the exact faces {ours[cutter][1]:6.2f} s "
              f"({len(xs) / ours[cutter][1]:9,.0f} CL points/s)")  # fmt: skip
    for label, tol, angle in MESHES:
        m = mesh(part.part, tol, angle)
        print(f"\n{label}: {len(m.triangles):,} triangles ({tol} mm / {angle:g} deg)")
        with tempfile.TemporaryDirectory() as tmp:
            files = []
            for name, arr in (("tri", m.vertices[m.triangles]), ("xs", xs), ("ys", ys)):
                files.append(str(Path(tmp) / f"{name}.npy"))
                np.save(files[-1], arr)
            for cutter, tool in TOOLS.items():
                if "--fine-flat" in sys.argv and tool.shape != "flat":
                    continue
                drop, t_ours, r = ours[cutter]
                tips = drop.z - r
                run = subprocess.run([sys.executable, "-c", OCL, *files, cutter, *map(str, _ocl_args(tool)), str(z_min),
                                      str(threads)], capture_output=True, text=True)  # fmt: skip
                if run.returncode != 0:
                    print(f"  OpenCAMLib {cutter}: died (exit {run.returncode}) on this mesh: {run.stderr[-200:]}")
                    continue
                out = json.loads(run.stdout)
                theirs, t_ocl = np.array(out["z"]), out["seconds"]
                on = np.isfinite(tips) & (theirs > z_min + 1e-6)
                nz = np.clip(np.abs(drop.n[:, 2]), 0.05, 1.0)
                gap = np.where(on, np.abs(theirs - tips) * nz, 0.0)
                far = np.nonzero(gap > 2 * tol)[0]
                print(f"  OpenCAMLib {cutter}: {t_ocl:6.2f} s ({len(xs) / t_ocl:9,.0f} CL points/s); "
                      f"ours / theirs speed {t_ocl / t_ours:5.2f}x")  # fmt: skip
                print(f"    height difference along the contact normal: median {np.median(gap[on]):.1e}, "
                      f"p99 {np.quantile(gap[on], 0.99):.1e} mm; {len(far)} points past twice the mesh "
                      f"tolerance")  # fmt: skip
                right = 0
                worst = far[np.argsort(-gap[far])][:TWIN_CHECKS]
                for i in worst:
                    mid = (theirs[i] + tips[i]) / 2
                    clear = tool_clearance(part.projector, tool, xs[i], ys[i], mid)
                    ok = (clear >= -1e-11) if theirs[i] > tips[i] else (clear < 0)
                    right += ok
                    if not ok and "-v" in sys.argv:
                        print(f"    ({xs[i]:.4f}, {ys[i]:.4f}): theirs {theirs[i]:.6f} ours {tips[i]:.6f} "
                              f"clearance {clear:.2e}")  # fmt: skip
                if len(worst):
                    print(f"    at the {len(worst)} largest, the exact twin sides with millcert at {right}")


if __name__ == "__main__":
    main(*(float(a) for a in sys.argv[1:2] if not a.startswith("-")))
