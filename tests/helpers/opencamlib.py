"""OpenCAMLib's BatchDropCutter for the tests, in a subprocess (its BullCutter is known to crash
on some meshes: the caller skips, saying so), with the cutter that matches each of our tools,
and the comparison of its heights with our drop-cutter's."""

import json
import math
import sys
import textwrap

import numpy as np
import pytest

from service.geometry.flat_drop import tool_clearance
from tests.helpers.processes import run

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import numpy as np, opencamlib as ocl
    tri = np.load(sys.argv[1]); xy = np.load(sys.argv[2])
    name, (a, b, c), z_min = sys.argv[3], map(float, sys.argv[4:7]), float(sys.argv[7])
    s = ocl.STLSurf()
    for t in tri:
        s.addTriangle(ocl.Triangle(*(ocl.Point(*map(float, p)) for p in t)))
    cut = {"BallCutter": lambda: ocl.BallCutter(a, c), "CylCutter": lambda: ocl.CylCutter(a, c),
           "BullCutter": lambda: ocl.BullCutter(a, b, c), "ConeCutter": lambda: ocl.ConeCutter(a, b, c),
           "BallConeCutter": lambda: ocl.BallConeCutter(a, b, c)}[name]()
    d = ocl.BatchDropCutter(); d.setSTL(s); d.setCutter(cut); d.setThreads(1)
    for x, y in xy:
        d.appendPoint(ocl.CLPoint(float(x), float(y), z_min))
    d.run()
    print(json.dumps([p.z for p in d.getCLPoints()]))
    """
)


def cutter_of(tool) -> tuple[str, float, float, float]:
    """OpenCAMLib's cutter for a tool and its three numbers (lengths 30 mm: longer than any
    wall of the part): a drill is a ConeCutter (half the point angle), a tapered ball a
    BallConeCutter (ball diameter 2 rt, cone to 2 ρ_max at the taper)."""
    if tool.shape == "drill":
        return "ConeCutter", tool.diameter, math.radians(tool.point_angle / 2), 30.0
    if tool.shape == "tapered":
        return "BallConeCutter", 2 * tool.tip_radius, 2 * tool.rho_max, math.radians(tool.taper_angle)
    name = {"ball": "BallCutter", "flat": "CylCutter", "bull": "BullCutter"}[tool.shape]
    return name, tool.diameter, tool.corner_radius, 30.0


def ocl_drop(tri_file, xy: np.ndarray, tool, z_min: float, tmp_path) -> np.ndarray:
    """OpenCAMLib's tip heights over each (x, y) (z_min where the cutter meets nothing)."""
    xy_file = tmp_path / "xy.npy"
    np.save(xy_file, np.asarray(xy, float))
    name, *numbers = cutter_of(tool)
    out = run([sys.executable, "-c", SCRIPT, str(tri_file), str(xy_file), name, *map(str, numbers), str(z_min)],
              timeout=900)  # fmt: skip
    if out.returncode < 0:
        pytest.skip(f"OpenCAMLib's {name} died (signal {-out.returncode}) on this mesh")
    assert out.returncode == 0, out.stderr
    return np.array(json.loads(out.stdout))


def agrees_with_opencamlib(part, tool, tolerance: float, tmp_path) -> str:
    """OpenCAMLib's drop-cutter on the part's STL at `tolerance` against ours, over the grooves,
    the normal blend, the butterfly and the smooth feature: the tip heights agree within the
    mesh's chordal error along the contact normal, but at a few points (under 5 %); there the
    exact twin halfway between says which is right, and it must be ours. What it found, as a
    line to print."""
    from cad.export import mesh

    m = mesh(part.part, tolerance, 2.0)
    tri_file = tmp_path / "tri.npy"
    np.save(tri_file, m.vertices[m.triangles])
    xs, ys = np.meshgrid(np.arange(20.0, 190.0, 2.5), np.arange(60.0, 195.0, 2.5))
    xs, ys = xs.ravel(), ys.ravel()
    z_min = part.box[2] - 1.0
    theirs = ocl_drop(tri_file, np.column_stack([xs, ys]), tool, z_min, tmp_path)
    d = part.tool_dropper(tool)
    drop = d.drop(xs, ys)
    ours = drop.z - d.r
    on = theirs > z_min + 1e-6
    assert np.array_equal(on, np.isfinite(ours))
    nz = np.clip(np.abs(drop.n[:, 2]), 0.05, 1.0)
    gap = np.where(on, np.abs(theirs - ours) * nz, 0.0)  # the height difference along the contact normal
    differ = np.nonzero(gap > tolerance * 1.5)[0]
    assert len(differ) < 0.05 * on.sum()
    for i in differ[np.argsort(-gap[differ])][:8]:
        mid = (theirs[i] + ours[i]) / 2
        clear = tool_clearance(part.projector, tool, xs[i], ys[i], mid)
        assert (clear >= -1e-11) if theirs[i] > ours[i] else (clear < 0), (xs[i], ys[i], theirs[i], ours[i])
    rest = np.delete(gap, differ)
    return f"{tool.describe()}: {on.sum()} points, {len(differ)} apart, elsewhere max {rest.max():.1e} mm"
