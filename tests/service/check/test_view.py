"""The 3D viewer's document (view.json): the block-worst choice against its slow twin on a real
check, a lone gouge kept at every stride, and the decoded arrays equal to the report's points."""

import base64
import json
import math

import numpy as np
import pytest

from cad.layout import layout
from service.check.params import CheckParams
from service.check.run import run_check
from service.check.statuses import GOUGE, STATUSES
from service.check.stored import load_result, save_result
from service.check.view import OFF_PART, choose, choose_reference, stride_for, view_data
from tests.helpers.toolpaths import path_of, plane_zigzag

# its module-scoped fixtures are built once: every test of the module on one xdist worker
pytestmark = pytest.mark.xdist_group("view")

R = 5.0


@pytest.fixture(scope="module")
def dome(part):
    """A real check over the dome and its blend, the path 0.05 mm too deep on one pass: in
    band, gouges and not-checkable points side by side."""
    x0, y0, x1, y1 = layout(R)["normal.blend"]
    pts = np.array(plane_zigzag(x0 - 6, x1 + 6, y0 - 6, y1 + 6, 2 * R + 2.0, 1.0))
    pts[len(pts) // 2, 2] = 2 * R - 0.05  # one plunge onto the cap's top: a gouge
    res = run_check(path_of(pts), CheckParams(R, grid_step=0.25, window=(x0, y0, x1, y1)), part)
    assert (res.status == GOUGE).any()
    return res


def decoded(view):
    kinds = {"x": "<f4", "y": "<f4", "z": "<f4", "e": "<f4", "status": "u1", "face": "<i2", "line": "<i4"}
    return {k: np.frombuffer(base64.b64decode(view["arrays"][k]), dtype=t) for k, t in kinds.items()}


@pytest.mark.parametrize("s", [1, 2, 3, 7])
def test_the_block_choice_equals_its_slow_twin(dome, s):
    fast, mx, my = choose(dome, s)
    slow, mx2, my2 = choose_reference(dome, s)
    assert (mx, my) == (mx2, my2) == (math.ceil(len(dome.xs) / s), math.ceil(len(dome.ys) / s))
    assert np.array_equal(fast, slow)


@pytest.mark.parametrize("s", [2, 5, 11])
def test_a_gouge_one_point_wide_is_kept_at_every_stride(dome, s):
    chosen, _, _ = choose(dome, s)
    have = chosen[chosen >= 0]
    # the deepest gouge (or one as deep: ties keep the block's first) is on the lattice
    assert dome.e[have].min() == np.nanmin(dome.e[dome.status == GOUGE])
    assert (dome.status[have] == GOUGE).sum() >= 1


def test_the_stride_keeps_the_lattice_within_the_budget():
    for nx, ny, budget in [(2001, 2001, 250_000), (10, 10, 250_000), (2001, 401, 1000), (7, 5000, 300)]:
        s = stride_for(nx, ny, budget)
        assert math.ceil(nx / s) * math.ceil(ny / s) <= budget
        assert s == 1 or math.ceil(nx / (s - 1)) * math.ceil(ny / (s - 1)) > budget  # the smallest such


def test_the_document_holds_the_reports_points(dome, tmp_path):
    """Through result.npz as the service stores it: at stride 1 every vertex is a grid point
    with its e, status, face and line; the document is plain JSON."""
    save_result(dome, tmp_path / "result.npz")
    stored = load_result(tmp_path / "result.npz")
    view = json.loads(json.dumps(view_data(stored, "not_certified", max_vertices=10**7)))
    assert view["stride"] == 1 and (view["nx"], view["ny"]) == (len(dome.xs), len(dome.ys))
    assert view["statuses"] == list(STATUSES) and view["verdict"] == "not_certified"
    a = decoded(view)
    n = view["nx"] * view["ny"]
    assert all(len(v) == n for v in a.values())
    k = dome.ij[:, 0] * view["nx"] + dome.ij[:, 1]
    assert np.array_equal(a["x"][k], dome.xs[dome.ij[:, 1]].astype(np.float32))
    assert np.array_equal(a["z"][k], dome.z_nominal.astype(np.float32))
    assert np.array_equal(a["e"][k], dome.e.astype(np.float32), equal_nan=True)
    assert np.array_equal(a["status"][k], dome.status) and np.array_equal(a["line"][k], dome.line)
    assert [view["faces"][f] for f in a["face"][k]] == [str(f) for f in dome.part.face_ids[dome.face]]
    off = np.ones(n, bool)
    off[k] = False
    assert (a["status"][off] == OFF_PART).all()


def test_a_coarse_document_takes_the_worst_of_each_block(dome):
    view = view_data(dome, max_vertices=500)
    a = decoded(view)
    s = view["stride"]
    assert s > 1 and view["nx"] * view["ny"] <= 500
    chosen, _, _ = choose(dome, s)
    have = chosen >= 0
    assert np.array_equal(a["e"][have], dome.e[chosen[have]].astype(np.float32), equal_nan=True)
    assert a["e"][have].min() == pytest.approx(np.nanmin(dome.e), abs=1e-6)  # the deepest gouge is there
