"""Toolpaths made by another CAM kernel — OpenCAMLib's drop-cutter on an STL of the part,
for each cutter it has (BallCutter, CylCutter, BullCutter, ConeCutter, BallConeCutter) —
checked by the service over the normal blend (plane, torus, sphere): the machined heights
equal the brute-force twin of the Z-buffer (`tool_low_reference`: every segment's swept
tool, golden section) to 1e-9 mm, and the report's deviations equal OpenCascade's signed
distance of the machined points to 1e-9 mm. OpenCAMLib runs in a subprocess (its BullCutter
is known to crash on some meshes: then the test skips and says so)."""

import numpy as np
import pytest

from service.toolpath.cutters import Tool, tool_from_json
from tests.helpers.opencamlib import ocl_drop

# its module-scoped fixtures are built once: every test of the module on one xdist worker
pytestmark = pytest.mark.xdist_group("opencamlib-paths")

CUTTERS = {
    "BallCutter": tool_from_json({"shape": "ball", "diameter": 10.0}),
    "CylCutter": Tool("flat", 10.0),
    "BullCutter": Tool("bull", 10.0, corner_radius=2.0),
    "ConeCutter": Tool("drill", 8.0, point_angle=60.0),
    "BallConeCutter": tool_from_json(
        {"shape": "tapered", "tip_radius": 0.5, "taper_angle": 15.0, "flute_length": 12.0}
    ),
}
WINDOW = (38.0, 73.0, 64.0, 99.0)  # the passes' extent: a quarter of the dome and its blend
REGION = (42.0, 77.0, 60.0, 95.0)  # what is checked, inside it


@pytest.fixture(scope="module")
def stl_triangles(part, tmp_path_factory):
    """The part's STL at the download's defaults (0.01 mm, 5°), as OpenCAMLib reads it (one
    file for every cutter): the paths are OpenCAMLib's, whatever the mesh; what is checked is
    our report of them, against our twins and OpenCascade."""
    from cad.export import mesh

    m = mesh(part.part, 0.01, 5.0)
    path = tmp_path_factory.mktemp("ocl") / "tri.npy"
    np.save(path, m.vertices[m.triangles])
    return path


@pytest.mark.parametrize("name", list(CUTTERS))
def test_an_opencamlib_path_checks_to_the_twins(part, stl_triangles, tmp_path, name):
    from service.check.params import CheckParams
    from service.check.run import run_check
    from service.geometry.kernels.cutters import tool_low_reference
    from service.geometry.projection import project_reference
    from service.toolpath.model import Toolpath

    tool = CUTTERS[name]
    x0, y0, x1, y1 = WINDOW
    xy = []
    # zig-zag: passes along x every mm, off the grid's lattice (a grid line exactly R from a CL
    # point is a tangency where the twin's inside test is ill-conditioned: 1e-8 mm off)
    for k, y in enumerate(np.arange(y0 + 0.291, y1, 1.0)):
        xs = np.arange(x0 + 0.137, x1, 0.5)
        xy += [(x, y) for x in (xs if k % 2 == 0 else xs[::-1])]
    xy = np.array(xy)
    pts = np.column_stack([xy, ocl_drop(stl_triangles, xy, tool, -50.0, tmp_path)])  # its CL points: the tips
    n = len(pts)
    path = Toolpath(pts, np.zeros(n, bool), np.full(n, 1000.0), np.arange(1, n + 1), np.zeros(n, bool),
                    reference="tip", tools=[tool], tool=np.zeros(n, np.int64))  # fmt: skip
    res = run_check(path, CheckParams(5.0, grid_step=0.25, window=REGION), part)
    k = np.random.default_rng(8).choice(len(res.e), 150, replace=False)
    gx, gy = res.xs[res.ij[k, 1]], res.ys[res.ij[k, 0]]
    zm = res.z_machined[res.ij[k, 0], res.ij[k, 1]]
    A, B = pts[:-1], pts[1:]
    for x, y, z in zip(gx, gy, zm, strict=True):
        # the segments whose tool can pass over (x, y): the others' twin is +inf
        t = np.clip(((x - A[:, 0]) * (B[:, 0] - A[:, 0]) + (y - A[:, 1]) * (B[:, 1] - A[:, 1]))
                    / np.maximum(((B - A)[:, :2] ** 2).sum(axis=1), 1e-300), 0, 1)  # fmt: skip
        near = np.hypot(A[:, 0] + t * (B[:, 0] - A[:, 0]) - x, A[:, 1] + t * (B[:, 1] - A[:, 1]) - y) <= tool.rho_max
        want = min(tool_low_reference(x, y, A[s], B[s], tool) for s in np.nonzero(near)[0])
        assert z == pytest.approx(want, abs=1e-9), (name, x, y)
    ok = np.isfinite(res.e[k])
    assert ok.mean() > 0.9
    M = np.column_stack([gx, gy, zm])[ok]
    occ = project_reference(part.projector.faces, part.part.shape, M, part.projector.fs.box)
    assert np.max(np.abs(res.e[k][ok] - occ.e)) < 1e-9, name
