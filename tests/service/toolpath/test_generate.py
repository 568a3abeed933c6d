"""The reference toolpaths on the real part: technique a is certified (out of band only where
the ball cannot reach), technique b shows the paper's failures, and both go through the
formats' writers and back."""

import math

import numpy as np
import pytest

from cad.layout import layout
from service.check.params import CheckParams
from service.check.report import summarize
from service.check.run import run_check
from service.check.statuses import GOUGE, STATUSES
from service.check.validation import CLASSES, experiment
from service.errors import ParameterError
from service.toolpath.formats.apt import read_apt, write_apt
from service.toolpath.formats.gcode import read_gcode, write_gcode
from service.toolpath.generate.files import generate
from service.toolpath.generate.params import GenerateParams, flat_step_over
from tests.helpers.rs274 import canonical_ends, needs_rs274

# its module-scoped fixtures are built once: every test of the module on one xdist worker
pytestmark = pytest.mark.xdist_group("generate")

R = 5.0
MT = HC = 0.01


@pytest.fixture(scope="module")
def runs(part):
    """The paper's experiment on the whole part, checked on a 0.25 mm grid."""
    return experiment(part, R, MT, HC, grid_step=0.25)


def test_flat_step_over_leaves_the_scallop_height():
    for r, h in ((5.0, 0.01), (3.0, 0.002), (1.0, 0.05)):
        s = flat_step_over(r, h)
        assert r - math.sqrt(r * r - s * s / 4) == pytest.approx(h, rel=1e-12)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"technique": "c"}, "technique"),
        ({"tool_radius": -1.0}, "tool_radius"),
        ({"chordal": 0.0}, "chordal"),
        ({"scallop": 6.0}, "scallop"),
        ({"reference": "side"}, "reference"),
        ({"window": (10, 0, 0, 10)}, "window"),
        ({"step_over": 11.0}, "step_over"),
        ({"feed": float("nan")}, "feed"),
    ],
)
def test_bad_parameters_name_their_field(kwargs, field):
    with pytest.raises(ParameterError) as err:
        GenerateParams(**kwargs)
    assert err.value.param == field


@pytest.mark.slow
def test_technique_a_is_certified_and_fails_only_where_the_ball_cannot_reach(runs):
    ex = runs["a"]["explained"]
    res = ex.result
    counts = np.bincount(res.status, minlength=len(STATUSES))
    assert counts[GOUGE] == 0 and np.nanmin(res.e) >= -MT  # no gouge beyond -Mt
    out = ex.classes >= 0
    # every out-of-band point is unreachable or at a concave place tighter than R (within
    # R + s/2 of a concave edge: the scallop a wall leaves by blocking the pass next to it)
    assert out.sum() > 1000
    assert not (ex.classes == CLASSES.index("toolpath")).any()
    assert (ex.classes == CLASSES.index("concave")).sum() < 1e-3 * len(res.e)
    # and the unreachable places are those of the paper: the small groove, walls' feet
    feats = {f for f, d in ex.summary.items() if d["unreachable"]}
    assert {"groove.small", "undercut", "cuboids.side"} <= feats


@pytest.mark.slow
def test_technique_a_spacing_follows_the_tolerances(part, runs):
    """Along a pass no two CL points are farther apart than the chord allows on curved
    faces; the step-over never exceeds the flat one by more than the curvature allows."""
    path = runs["a"]["path"]
    pts = path.points
    ys = np.unique(np.round(pts[:, 1], 9))
    steps = np.diff(ys)
    s_flat = flat_step_over(R, HC)
    assert steps.max() <= s_flat * 1.0000001
    assert np.median(steps) > 0.4 * s_flat
    # every CL point is the drop-cutter's height there, or above it where the path rises or
    # falls vertically at a jump (never below: the ball would be in the part)
    D = part.drop(pts[:, 0], pts[:, 1], R)
    assert np.all(pts[:, 2] >= D - 1e-9)
    assert np.mean(np.abs(pts[:, 2] - D) < 1e-9) > 0.9


@pytest.mark.slow
def test_technique_b_shows_the_papers_failures(part, runs):
    ex = runs["b"]["explained"]
    res = ex.result
    s = ex.summary
    assert summarize(res)["verdict"] == "not_certified"
    # the butterfly's second triangle: the parametric normal points down there, and the
    # ball is centred R below the surface: gouges of 2R
    but = s["normal.butterfly"]
    assert but["toolpath"] > 100 and but["worst_gouge"] == pytest.approx(-2 * R, abs=0.05)
    # by the face each vertical line meets: the inverted triangle gouged all over, the other
    # only where the balls under its neighbour reach
    zn, fn, nn = part.nominal(res.xs, res.ys)
    vface = part.face_ids[np.maximum(fn[res.ij[:, 0], res.ij[:, 1]], 0)]
    up, down = res.e[vface == "normal.butterfly:patch:up"], res.e[vface == "normal.butterfly:patch:down"]
    assert np.percentile(up, 95) < -0.9 * R
    assert -MT <= np.percentile(down, 95) <= MT + HC
    # concave places tighter than R machined by the offset: the small groove gouged
    assert s["groove.small"]["worst_gouge"] < -1.0 and s["groove.small"]["toolpath"] > 100
    # no interference check: the ball enters the walls next to the faces it follows
    assert s["cuboids.top"]["worst_gouge"] < -0.1 and s["sharp.block"]["worst_gouge"] < -1.0


@pytest.mark.parametrize("technique", ["a", "b"])
def test_paths_go_through_the_writers_and_back(part, technique):
    x0, y0, x1, y1 = layout(R)["normal.blend"]
    p = GenerateParams(technique=technique, window=(x0, y0, x0 + 20, y0 + 10), reference="tip")
    path = generate(part, p)
    assert len(path) > 50 and path.reference == "tip"
    g = read_gcode(write_gcode(path, digits=5), units="mm", reference="tip")
    # a machine-ready program: down to the first point from the clearance height, the path, up
    assert len(g) == len(path) + 4 and np.allclose(g.points[3:-1], path.points, atol=1e-5)
    assert np.array_equal(g.rapid[4:-1], path.rapid[1:])
    a = read_apt(write_apt(path, digits=5), units="mm", reference="tip")
    assert np.allclose(a.points, path.points, atol=1e-5)
    assert a.tool_radius == pytest.approx(R)


@needs_rs274
def test_a_reference_program_is_machine_ready_and_runs_on_linuxcncs_interpreter(part, tmp_path):
    """The tool named in a comment the reader reads back (it checks without a radius), T1 M6
    with its length offset, the spindle and the coolant, a safe approach from the clearance
    height and a retract to it, the end codes; LinuxCNC's interpreter runs it to its end
    through the same moves as our reader."""
    from service.check.admission import prepare
    from service.check.params import CheckRequest

    x0, y0, _, _ = layout(R)["normal.blend"]
    p = GenerateParams(technique="a", window=(x0, y0, x0 + 20, y0 + 10), spindle=12000, coolant=True)
    path = generate(part, p)
    text = write_gcode(path)
    lines = text.splitlines()
    assert lines[2] == "(T1 D=10 CR=5 - BALL END MILL)" and lines[4:6] == ["T1 M6", "S12000 M3"]
    safe = path.points[:, 2].max() + 5.0
    assert lines[6].startswith("G0 G43 H1 X") and lines[6].endswith(f"Z{safe:.4f}") and lines[7] == "M8"
    assert lines[-6:] == [lines[-6], f"G0 Z{safe:.4f}", "M9", "M5", "M30", "%"]
    checked, params = prepare(text.encode(), CheckRequest(grid_step=1))  # no radius given: the comment's
    assert [t.describe() for t in checked.tools] == ["ball D10"] and params.tool_radius == R
    assert not [w for w in checked.warnings if "starts here" in w]  # its first move gives every axis
    ends = canonical_ends(text, tmp_path, tool_table="T1 P1 Z0 D10 ;\n")
    assert np.allclose(ends[-len(checked) :], checked.points, atol=2e-4)  # rs274 prints 4 decimals


def test_technique_a_in_a_window_checks_in_band(part):
    """A small window over the dome: certified at Mt = hc = 0.01 on a fine grid."""
    x0, y0, x1, y1 = layout(R)["normal.blend"]
    w = (x0, y0, x1, y1)
    path = generate(part, GenerateParams(technique="a", window=w))
    res = run_check(path, CheckParams(R, grid_step=0.1, window=(x0 + R, y0 + R, x1 - R, y1 - R)), part)
    s = summarize(res)
    assert s["summary"]["gouge"] == 0 and s["summary"]["excess"] == 0


def test_technique_b_machines_the_dome_in_band(part):
    """The sphere cap's frame is left-handed, so its parametric normal points into the
    solid: the offset goes to the side a CAM user gives the surface (outward), and the cap
    and its concave blend (tube 1.5R > R) are machined within the band."""
    x0, y0, x1, y1 = layout(R)["normal.blend"]
    path = generate(part, GenerateParams(technique="b", window=(x0, y0, x1, y1)))
    res = run_check(path, CheckParams(R, grid_step=0.25, window=(x0 + R, y0 + R, x1 - R, y1 - R)), part)
    s = summarize(res)["summary"]
    assert s["uncut"] == 0 and s["gouge"] == 0 and s["excess"] == 0 and s["in_band"] > 10_000
