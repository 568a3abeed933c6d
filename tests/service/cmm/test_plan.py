"""The CMM probe plan on the real part: points chosen among the CL points of a technique-a
path, each move of the stylus clear of the solid by OpenCascade's own distance, points the
stylus cannot reach left out with their reason, and the DMIS program valid by the strict
reader (which refuses each broken form with its line)."""

import numpy as np
import pytest
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
from OCP.BRepExtrema import BRepExtrema_DistShapeShape
from OCP.gp import gp_Pnt

from service.cmm.dmis import read_program, write_program
from service.cmm.params import PlanParams
from service.cmm.plan import plan_csv, probe_plan, routes
from service.errors import ParameterError, ParseError
from service.toolpath.formats.gcode import write_gcode
from service.toolpath.generate.files import generate
from service.toolpath.generate.params import GenerateParams
from tests.helpers.cli import millcert

# its module-scoped fixtures are built once: every test of the module on one xdist worker
pytestmark = pytest.mark.xdist_group("cmm-plan")

DOME_AND_GROOVES = (15.0, 50.0, 125.0, 100.0)  # the dome, the butterfly, and the grooves' ends


@pytest.fixture(scope="module")
def path(part):
    return generate(part, GenerateParams(technique="a", window=DOME_AND_GROOVES, scallop=0.05))


@pytest.fixture(scope="module")
def plan(part, path):
    return probe_plan(part, path, 5.0, PlanParams(spacing=6.0))


def occ_distance(part, p: np.ndarray) -> float:
    v = BRepBuilderAPI_MakeVertex(gp_Pnt(*map(float, p))).Vertex()
    d = BRepExtrema_DistShapeShape(v, part.part.shape)
    return d.Value()


def test_points_are_cl_contacts_with_their_exact_normal(part, path, plan):
    assert len(plan.points) > 40 and plan.candidates > len(plan.points)
    P = np.array([q.P for q in plan.points])
    n = np.array([q.n for q in plan.points])
    proj = part.projector.project(P + 1e-3 * n)
    assert np.allclose(proj.e, 1e-3, atol=1e-7)  # on the face, n its outward normal
    centres = path.centers(5.0)[[q.cl_index for q in plan.points]]
    assert np.allclose(np.linalg.norm(centres - P, axis=1), 5.0, atol=0.5)  # the ball's contact
    assert {"normal.blend", "block"} <= {q.feature for q in plan.points}
    counts = {f: sum(q.feature == f for q in plan.points) for f in {q.feature for q in plan.points}}
    assert all(c >= 3 for f, c in counts.items() if sum(1 for q in plan.points if q.feature == f))


def test_every_move_is_clear_by_opencascades_distance(part, plan):
    p = plan.params
    r, rs = p.tip_diameter / 2, p.shaft_diameter / 2
    pts = plan.points[:: max(1, len(plan.points) // 15)]
    P = np.array([q.P for q in pts])
    n = np.array([q.n for q in pts])
    st = routes(P, n, plan.z_clear, p)
    for k in range(len(pts)):
        moves = [
            (st["above_approach"][k], st["approach"][k]),
            (st["approach"][k], st["contact"][k] + p.margin * n[k]),
            (st["retract"][k], st["above_retract"][k]),
        ]
        for a, b in moves:
            for t in np.linspace(0, 1, 12):
                c = a + t * (b - a)
                assert occ_distance(part, c) > r + p.margin * 0.5 - 1e-9
        for t in np.linspace(0, 1, 5):  # the shaft during the approach
            c = st["approach"][k] + t * (st["contact"][k] - st["approach"][k])
            for up in np.linspace(r, p.stylus_length, 8):
                assert occ_distance(part, c + [0, 0, up]) > rs + p.margin - 1e-9
        assert occ_distance(part, st["contact"][k]) == pytest.approx(r, abs=1e-6)


def test_a_tip_too_large_for_a_groove_leaves_its_points_out_with_the_reason(part):
    # the slot of width 2R = 10 mm: the tool's ball touches its walls; a 12 mm ruby cannot go
    # down into it, a 2 mm one can
    slot = generate(part, GenerateParams(technique="a", window=(84.0, 165.0, 96.0, 185.0), scallop=0.05))
    big = probe_plan(part, slot, 5.0, PlanParams(spacing=2.0, tip_diameter=12.0, shaft_diameter=4.0))
    out = [q for q in big.left_out if q["feature"] == "groove.tangent"]
    assert out and all("tighter than the tip" in q["reason"] for q in out), {q["reason"] for q in out}
    assert not any(q.feature == "groove.tangent" for q in big.points)
    assert all(q["toolpath_line"] > 0 and len(q["P"]) == 3 for q in out)  # listed with where and why
    small = probe_plan(part, slot, 5.0, PlanParams(spacing=2.0, tip_diameter=2.0, shaft_diameter=1.0))
    assert any(q.feature == "groove.tangent" for q in small.points)


def test_the_program_is_valid_by_the_strict_reader_and_round_trips(plan):
    prog = write_program(plan, "dome and grooves")
    assert max(len(line) for line in prog.splitlines()) <= 80
    got = read_program(prog)
    assert [q.label for q in got] == [q.label for q in plan.points]
    assert np.allclose([q.xyz for q in got], [q.P for q in plan.points], atol=1e-6)
    assert np.allclose([q.ijk for q in got], [q.n for q in plan.points], atol=1e-6)
    csv = plan_csv(plan).splitlines()
    assert csv[0] == "label,feature,face,x,y,z,i,j,k" and len(csv) == len(plan.points) + 1


@pytest.mark.parametrize(
    "break_it, code",
    [
        (lambda t: "".join(t.rsplit("ENDMES\n", 1)), "dmis-endmes"),
        (lambda t: t.replace("ENDMES\n", "", 1), "dmis-meas"),
        (lambda t: t.replace("OUTPUT/FA(P0002)\n", ""), "dmis-output"),
        (lambda t: t.replace("MEAS/POINT,F(P0003),1", "MEAS/POINT,F(P0003),2"), "dmis-ptmeas"),
        (lambda t: t.replace("F(P0002)=", "F(P0001)=", 1), "dmis-duplicate"),
        (lambda t: t.replace("ENDFIL\n", ""), "dmis-end"),
        (lambda t: t.replace("UNITS/MM,ANGDEC\n", ""), "dmis-units"),
        (lambda t: t.replace("SNSLCT/S(STY1)", "SNSLCT/S(STY1)" + " " * 80), "dmis-line-length"),
        (lambda t: t.replace("GOTO/", "GOTOO/", 1), "dmis-statement"),
    ],
)
def test_the_strict_reader_refuses_each_broken_form_with_its_line(plan, break_it, code):
    with pytest.raises(ParseError) as err:
        read_program(break_it(write_program(plan, "x")))
    assert code in {i.code for i in err.value.issues}
    assert all(i.line >= 1 for i in err.value.issues)


def test_bad_plan_parameters_are_named():
    with pytest.raises(ParameterError, match="shaft_diameter"):
        PlanParams(tip_diameter=1.0, shaft_diameter=2.0)
    with pytest.raises(ParameterError, match="spacing"):
        PlanParams(spacing=-1)


def test_the_command_line_writes_the_plan(part, path, tmp_path):
    (tmp_path / "p.nc").write_text(write_gcode(path))
    out = millcert("probe-plan", tmp_path / "p.nc", "--tool-radius", "5", "--spacing", "10", "--out", tmp_path / "plan")
    assert out.returncode == 0, out.stderr
    assert "points planned" in out.stdout
    assert read_program((tmp_path / "plan" / "program.dmi").read_text())


def test_the_compiled_box_distance_equals_its_numpy_twin(part):
    from service.geometry.kernels.cells import box_distance, box_distance_reference

    rng = np.random.default_rng(2)
    pts = np.concatenate([rng.uniform(-30, 230, (4000, 3)), rng.uniform(0, 200, (1000, 3)) * [1, 1, 0]])
    box = part.projector.fs.box
    assert np.allclose(box_distance(pts, box), box_distance_reference(pts, box), rtol=0, atol=1e-12)
    assert (box_distance(pts, box) >= 0).all()
