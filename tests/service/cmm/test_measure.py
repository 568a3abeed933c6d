"""The machining-process link, end to end on the real part: e_s along the normal against its
brute-force twin, the virtual CMM round trip (plan → measured with a known machine error and
σ = 2 µm → DMIS results out and in → the recovered machine error matches the field), e_m
against OpenCascade's signed distance, and strict reading of measured files."""

import numpy as np
import pytest

from service.check.run import segments_of
from service.cmm.dmis import read_program, write_program
from service.cmm.measure import (
    FIELDS,
    machine_error,
    read_measurements,
    three_way,
    virtual_cmm,
    write_results,
)
from service.cmm.params import PlanParams
from service.cmm.plan import plan_json, probe_plan
from service.cmm.simulated import (
    SegmentBins,
    simulated_deviation,
    simulated_deviation_reference,
    simulated_deviation_tools,
    simulated_deviation_tools_reference,
    simulated_for,
)
from service.errors import ParseError
from service.geometry.projection import project_reference
from service.toolpath.generate.files import generate
from service.toolpath.generate.params import GenerateParams

# its module-scoped fixtures are built once: every test of the module on one xdist worker
pytestmark = pytest.mark.xdist_group("cmm-measure")

SIGMA = 0.002
WINDOW = (15.0, 50.0, 125.0, 100.0)


@pytest.fixture(scope="module")
def setup(part):
    path = generate(part, GenerateParams(technique="a", window=WINDOW, scallop=0.05))
    plan = plan_json(probe_plan(part, path, 5.0, PlanParams(spacing=4.0)))
    P = np.array([q["P"] for q in plan["points"]])
    n = np.array([q["n"] for q in plan["points"]])
    a, b, _, _ = segments_of(path, 5.0)
    return path, plan, P, n, simulated_deviation(P, n, a, b, 5.0), (a, b)


def test_the_simulated_deviation_along_the_normal_matches_its_brute_force_twin(setup):
    path, plan, P, n, e_s, (a, b) = setup
    pick = np.arange(0, len(P), max(1, len(P) // 25))
    # only a capsule within R + reach of P can meet the line within reach of P
    ab = b - a
    t = np.clip(np.einsum("kmj,mj->km", P[pick, None, :] - a[None], ab) / np.maximum((ab * ab).sum(1), 1e-300), 0, 1)
    gap = np.linalg.norm(a[None] + t[..., None] * ab[None] - P[pick, None, :], axis=2)
    near = (gap <= 5.0 + 5.0 + 1e-9).any(axis=0)
    slow = simulated_deviation_reference(P[pick], n[pick], a[near], b[near], 5.0)
    fast = simulated_deviation(P[pick], n[pick], a[near], b[near], 5.0)
    assert np.array_equal(np.isfinite(fast), np.isfinite(slow))
    ok = np.isfinite(fast)
    assert ok.sum() > 10 and np.abs(fast[ok] - slow[ok]).max() < 1e-9
    assert np.allclose(fast, e_s[pick])  # the same with every segment
    # technique a at hc = 0.05 leaves at most the scallop (and the band's chordal) as excess
    assert np.nanmax(e_s[np.isfinite(e_s)]) < 0.2 and np.nanmin(e_s) > -0.01


def test_e_s_through_tangled_capsules_matches_the_twin():
    """Random short capsules around each point, so that the line leaves and re-enters them:
    the union's first gap below a cut point, the first entry above an uncut one, both against
    the bisection twin."""
    rng = np.random.default_rng(11)
    for trial in range(6):
        P = rng.uniform(-1, 1, (6, 3))
        n = rng.normal(size=(6, 3))
        n /= np.linalg.norm(n, axis=1)[:, None]
        a = rng.uniform(-4, 4, (40, 3))
        b = a + rng.normal(0, 1.5, (40, 3))
        r = rng.uniform(0.3, 1.2)
        fast = simulated_deviation(P, n, a, b, r)
        slow = simulated_deviation_reference(P, n, a, b, r, samples=10001)
        assert np.array_equal(np.isinf(fast), np.isinf(slow)), trial
        ok = np.isfinite(fast)
        assert np.abs(fast[ok] - slow[ok]).max(initial=0) < 1e-9, trial
        assert (fast[ok] < 0).any() or trial > 0  # cut points are met


def test_e_s_for_any_cutter_on_a_ball_is_the_capsules_closed_form(setup):
    """The general e_s (the region on or above each move's swept tool, by line_intervals) with
    a ball, on the plan's lines: the capsules' closed form (the two regions differ only over a
    capsule, where no line from a nominal point along its outward normal goes)."""
    from service.check.run import tip_segments
    from service.toolpath.cutters import ball

    path, plan, P, n, e_s, _ = setup
    tool = ball(5.0)
    a, b, _, _ = tip_segments(path, [tool], np.zeros(len(path), np.int64))
    general = simulated_deviation_tools(P, n, a, b, np.zeros(len(a), np.int64), [tool])
    assert np.array_equal(np.isfinite(general), np.isfinite(e_s))
    ok = np.isfinite(e_s)
    assert ok.sum() > 20 and np.abs(general[ok] - e_s[ok]).max() < 1e-9


@pytest.mark.parametrize("shape", ["bull", "flat", "tapered"])
def test_e_s_of_other_cutters_matches_the_twin(shape):
    """Short moves of a bull-nose, a flat end and a tapered ball around points with lines in
    every direction, so that lines enter, leave and re-enter what the moves remove: the kernel
    (concave maximum, then bisection, on the kernels' tool_low) against the twin (membership
    by the tool model's golden section, sampled, then bisection)."""
    from service.toolpath.cutters import Tool

    tool = {
        "bull": Tool("bull", diameter=4.0, corner_radius=0.8),
        "flat": Tool("flat", diameter=3.0),
        "tapered": Tool("tapered", diameter=0.0, tip_radius=0.5, taper_angle=10.0, flute_length=4.0),
    }[shape]
    rng = np.random.default_rng({"bull": 1, "flat": 2, "tapered": 3}[shape])
    P = rng.uniform(-1, 1, (5, 3))
    n = rng.normal(size=(5, 3))
    n[0] = (0.0, 0.0, 1.0)  # a vertical line too
    n /= np.linalg.norm(n, axis=1)[:, None]
    a = rng.uniform(-3, 3, (8, 3)) - np.array([0.0, 0.0, 1.0])
    b = a + rng.normal(0, 1.5, (8, 3))
    tool_of = np.zeros(len(a), np.int64)
    fast = simulated_deviation_tools(P, n, a, b, tool_of, [tool], reach=3.0)
    slow = simulated_deviation_tools_reference(P, n, a, b, tool_of, [tool], reach=3.0, samples=601)
    assert np.array_equal(np.isinf(fast), np.isinf(slow)), (fast, slow)
    ok = np.isfinite(fast)
    assert ok.sum() >= 2 and np.abs(fast[ok] - slow[ok]).max() < 1e-9, (fast, slow)


def test_e_s_of_a_flat_end_over_a_plane_is_its_closed_form():
    """A flat end (D 6) moved along x at z = 1 over points of the plane z = 0 with normal +z:
    e_s is 1 under the tool's footprint (|y| <= 3), none past it; tilted lines (n in the xz
    plane at angle θ from z) meet the tool's bottom at 1 / cos θ."""
    from service.toolpath.cutters import Tool

    tool = Tool("flat", diameter=6.0)
    a, b = np.array([[-20.0, 0.0, 1.0]]), np.array([[20.0, 0.0, 1.0]])
    ys = np.array([0.0, 1.0, 2.9, 3.1])
    P = np.column_stack([np.zeros(4), ys, np.zeros(4)])
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    got = simulated_deviation_tools(P, n, a, b, np.zeros(1, np.int64), [tool])
    assert np.allclose(got[:3], 1.0, atol=1e-12) and np.isinf(got[3])
    th = np.radians([10.0, 30.0, 45.0])
    tilted = np.column_stack([np.sin(th), np.zeros(3), np.cos(th)])
    got = simulated_deviation_tools(np.zeros((3, 3)), tilted, a, b, np.zeros(1, np.int64), [tool])
    assert np.allclose(got, 1.0 / np.cos(th), atol=1e-12)


def test_a_bull_nose_toolpath_gets_a_plan_and_its_e_s(part):
    """Technique a with a bull-nose over a window of the dome: a probe plan from its CL points
    (contacts from the bull-nose's drop-cutter), its points on the exact faces, and e_s along
    their normals: within the scallop technique a leaves, and equal to the general kernel's
    value through simulated_for."""
    window = (40.0, 75.0, 62.0, 97.0)
    path = generate(part, GenerateParams(tool_shape="bull", corner_radius=2.0, window=window, scallop=0.05))
    assert path.tools[0].shape == "bull"
    plan = plan_json(probe_plan(part, path, 5.0, PlanParams(spacing=4.0)))
    assert len(plan["points"]) >= 10
    P = np.array([q["P"] for q in plan["points"]])
    n = np.array([q["n"] for q in plan["points"]])
    on = part.projector.project(P)
    assert np.abs(on.e).max() < 1e-6  # on the exact faces
    e_s = simulated_for(path, P, n, 5.0)
    ok = np.isfinite(e_s)
    assert ok.mean() > 0.9
    assert e_s[ok].max() < 0.2 and e_s[ok].min() > -0.01  # touched, at most the scallop left


def test_a_tapered_toolpath_gets_a_plan_and_its_e_s(part):
    """Technique a with a tapered ball (tip radius 1, 5°) over the tangent groove: a probe plan
    from its CL points (contacts from the tapered drop-cutter: the tip ball's and the cone's),
    its points on the exact faces, and e_s along their normals within what technique a leaves."""
    window = (78.0, 150.0, 102.0, 200.0)
    gp = GenerateParams(tool_shape="tapered", tool_radius=1.0, taper_angle=5.0, flute_length=30.0, window=window,
                        scallop=0.02)  # fmt: skip
    path = generate(part, gp)
    assert path.tools[0].shape == "tapered"
    plan = plan_json(probe_plan(part, path, 5.0, PlanParams(spacing=4.0)))
    assert len(plan["points"]) >= 10
    P = np.array([q["P"] for q in plan["points"]])
    n = np.array([q["n"] for q in plan["points"]])
    assert np.abs(part.projector.project(P).e).max() < 1e-6
    assert {q["feature"] for q in plan["points"]} >= {"groove.tangent"}
    e_s = simulated_for(path, P, n, 5.0)
    ok = np.isfinite(e_s)
    assert ok.mean() > 0.9
    assert e_s[ok].max() < 0.03 + 1e-9 and e_s[ok].min() > -gp.chordal  # the scallop; the chords at the edges


def test_the_segment_bins_keep_what_the_box_test_over_all_keeps():
    """SegmentBins.near against the plain box test over every segment: short and long
    segments (a 150 mm pass across many cells), boxes inside, across and outside the bins."""
    rng = np.random.default_rng(5)
    a = rng.uniform(0, 100, (3000, 3))
    b = a + rng.normal(0, 1.0, (3000, 3))
    b[:20] = a[:20] + rng.uniform(-150, 150, (20, 3))
    bins = SegmentBins(a, b, 5.0)
    lo, hi = np.minimum(a, b) - 5.0, np.maximum(a, b) + 5.0
    for _ in range(300):
        c = rng.uniform(-60, 160, 3)
        h = rng.uniform(0, 8, 3)
        want = np.nonzero(np.all(hi >= c - h, axis=1) & np.all(lo <= c + h, axis=1))[0]
        assert np.array_equal(bins.near(c - h, c + h), want)
    assert len(SegmentBins(a[:0], b[:0], 5.0).near(np.zeros(3), np.ones(3))) == 0


@pytest.mark.parametrize("field", [f for f in FIELDS if f != "none"] + ["none"])
def test_the_virtual_cmm_round_trip_recovers_the_machine_error(part, setup, field):
    path, plan, P, n, e_s, _ = setup
    ok = np.isfinite(e_s)
    truth = machine_error(field, 0.02, P, n)
    M = virtual_cmm(P, n, np.where(ok, e_s, 0.0), truth, SIGMA, seed=7)
    labels = [q["label"] for q in plan["points"]]
    text = write_results([lab for lab, k in zip(labels, ok, strict=True) if k], M[ok], n[ok], "virtual")
    measured = read_measurements(text, set(labels))
    assert sorted(measured.points) == sorted(lab for lab, k in zip(labels, ok, strict=True) if k)
    rep = three_way(part, plan, measured.points, path, 5.0, (-0.01, 0.06), machine_tolerance=0.01)
    got = {r["label"]: r["machine_error"] for r in rep["points"]}
    for feature in {q["feature"] for q in plan["points"]}:
        idx = [k for k, q in enumerate(plan["points"]) if q["feature"] == feature and q["label"] in got]
        if len(idx) < 3:
            continue
        resid = np.array([got[plan["points"][k]["label"]] for k in idx]) - truth[idx]
        assert np.sqrt(np.mean(resid**2)) <= 1.5 * SIGMA, (field, feature)
    assert rep["missing"] == [lab for lab, k in zip(labels, ok, strict=True) if not k]
    if field == "none":
        assert rep["summary"]["verdicts"]["process"] == "certified"
    if field == "offset":
        assert rep["summary"]["verdicts"]["process"] == "not_certified"


def test_the_measured_deviation_is_opencascades_signed_distance(part, setup):
    path, plan, P, n, e_s, _ = setup
    M = P[:20] + np.linspace(-0.05, 0.05, 20)[:, None] * n[:20]
    fast = part.projector.project(M).e
    slow = project_reference(part.part.faces, part.part.shape, M).e
    assert np.abs(fast - slow).max() < 1e-9


def test_labels_and_counts_survive_dmis_out_and_in(setup, part):
    path, plan, P, n, e_s, _ = setup
    labels = [q["label"] for q in plan["points"]]
    text = write_results(labels, P, n, "plain")
    assert max(len(line) for line in text.splitlines()) <= 80
    got = read_measurements(text, set(labels))
    assert list(got.points) == labels and np.allclose([got.points[k] for k in labels], P, atol=1e-6)


@pytest.mark.parametrize(
    "text, units, code",
    [
        ("DMISMN/'x',05.2\nFA(P0001)=FEAT/POINT,CART,1,2,3\nENDFIL\n", None, "units-missing"),
        ("DMISMN/'x',05.2\nUNITS/MM,ANGDEC\nFA(Q9)=FEAT/POINT,CART,1,2,3\nENDFIL\n", None, "unknown-label"),
        (
            "DMISMN/'x',05.2\nUNITS/MM,ANGDEC\nFA(P0001)=FEAT/POINT,CART,1,2,3\nFA(P0001)=FEAT/POINT,CART,1,2,3\n",
            None,
            "duplicate-label",
        ),
        ("DMISMN/'x',05.2\nUNITS/MM,ANGDEC\nFA(P0001)=FEAT/POINT,CART,1,2\nENDFIL\n", None, "dmis-result"),
        ("DMISMN/'x',05.2\nUNITS/MM,ANGDEC\nFA(P0001)=FEAT/POINT,CART,1e400,2,3\n", None, "bad-number"),
        ("DMISMN/'x',05.2\nUNITS/MM,ANGDEC\nFA(P0001)=FEAT/POINT,CART,$\n", None, "dmis-continuation"),
        ("label,x,y,z\nP0001,1,2,3\n", None, "units-missing"),
        ("label,x,y,z\nP0001,1,2\n", "mm", "csv-columns"),
        ("label,x,y,z\nP0001,1,2,nan\n", "mm", "bad-number"),
        ("x,y,z\n1,2,3\n", "mm", "csv-header"),
        ("DMISMN/'x',05.2\nUNITS/INCH,ANGDEC\nFA(P0001)=FEAT/POINT,CART,1,2,3\n", "mm", "units-conflict"),
    ],
)
def test_bad_measured_files_are_refused_with_their_line(text, units, code):
    with pytest.raises(ParseError) as err:
        read_measurements(text, {"P0001", "P0002"}, units)
    assert code in {i.code for i in err.value.issues}


def test_inch_results_are_converted(setup):
    text = "DMISMN/'x',05.2\nUNITS/INCH,ANGDEC\nFA(P0001)=FEAT/POINT,CART,1,2,0.5\nENDFIL\n"
    got = read_measurements(text, {"P0001"})
    assert np.allclose(got.points["P0001"], [25.4, 50.8, 12.7]) and got.units == "inch"


def test_a_plan_program_is_no_results_file(part, setup):
    path, plan, *_ = setup
    program = write_program(probe_plan(part, path, 5.0, PlanParams(spacing=30.0)), "p")
    assert read_program(program)
    with pytest.raises(ParseError):
        read_measurements(program, {q["label"] for q in plan["points"]})


def test_the_command_line_round_trip(part, tmp_path):
    import json

    from service.toolpath.formats.gcode import write_gcode
    from tests.helpers.cli import millcert

    path = generate(part, GenerateParams(technique="a", window=(18.0, 53.0, 62.0, 97.0), scallop=0.05))
    nc = tmp_path / "dome.nc"
    nc.write_text(write_gcode(path))

    def run(*args):
        out = millcert(*args)
        assert out.returncode == 0, out.stderr
        return out.stdout

    run("probe-plan", str(nc), "--tool-radius", "5", "--spacing", "6", "--out", str(tmp_path / "plan"))
    results = tmp_path / "r.dmi"
    run("cmm", "simulate", str(tmp_path / "plan"), str(nc), "--tool-radius", "5", "--field", "offset",
        "--amount", "0.03", "--out", str(results))  # fmt: skip
    said = run("measure", str(tmp_path / "plan"), str(nc), str(results), "--tool-radius", "5", "--out",
               str(tmp_path / "m"))  # fmt: skip
    assert "process not_certified" in said
    rep = json.loads((tmp_path / "m" / "measurement.json").read_text())
    assert abs(rep["summary"]["machine"]["mean"] - 0.03) < 0.002
