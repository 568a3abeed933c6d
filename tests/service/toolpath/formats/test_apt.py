"""APT CLDATA as NX and CAMWorks write it: NURBS CL curves, UNIT/MM, six-number CIRCLE,
records without geometry, INSERT text and code. Files written here in the posts' style."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from service.errors import ParseError
from service.toolpath.formats import read_toolpath
from service.toolpath.formats.compensation import CompRadii
from service.toolpath.formats.splines import clamped_knots, curve_point, spline_chords

NX_HEAD = (
    "TOOL PATH/FIXED_CONTOUR,TOOL,BALL_MILL\nTLDATA/MILL,10.0000,5.0000,75.0000,0.0000,0.0000\n"
    "MSYS/0.0000,0.0000,0.0000,1.0000000,0.0000000,0.0000000,0.0000000,1.0000000,0.0000000\n"
    "$$ centerline data\nPAINT/PATH\nRAPID\nGOTO/0.0000,0.0000,20.0000,0.0000000,0.0000000,1.0000000\n"
    "FEDRAT/MMPM,250.0000\nGOTO/0.0000,0.0000,10.0000\n"
)


def read(text: str, **kw):
    return read_toolpath(text.encode(), format="apt", units="mm", **kw)


def test_an_nx_nurbs_curve_is_cut_into_chords_on_the_curve():
    text = NX_HEAD + (
        "NURBS/\nKNOT/0.2500000,0.5000000,0.7500000,1.0000000\nCNTRL/10.0000,0.0000,10.0000\n"
        "CNTRL/20.0000,10.0000,8.0000\nCNTRL/30.0000,0.0000,6.0000\nCNTRL/40.0000,10.0000,4.0000\n"
        "CNTRL/50.0000,0.0000,2.0000\nCNTRL/60.0000,0.0000,0.0000\nPAINT/COLOR,31\nGOTO/70,0,0\nEND\n"
    )
    tp = read(text)
    ctrl = [[0, 0, 10], [10, 0, 10], [20, 10, 8], [30, 0, 6], [40, 10, 4], [50, 0, 2], [60, 0, 0]]
    knots, degree = clamped_knots([0.25, 0.5, 0.75, 1.0], len(ctrl))
    assert degree == 3
    on_curve = tp.points[(tp.line == 10)]
    assert np.allclose(on_curve[-1], [60, 0, 0])  # clamped: it ends on its last control point
    ts = np.linspace(0, 1, 4001)
    dense = np.array([curve_point(t, ctrl, knots, degree) for t in ts])
    # every chord point is a point of the curve (its parameter found by a bounded 1D search)...
    for p in on_curve:
        i = int(np.argmin(np.linalg.norm(dense - p, axis=1)))
        lo, hi = ts[max(i - 1, 0)], ts[min(i + 1, len(ts) - 1)]
        best = minimize_scalar(
            lambda t, p=p: math.dist(curve_point(t, ctrl, knots, degree), p),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-13},
        )
        assert best.fun < 1e-5  # the 1D search's own precision (xatol in t, ~100 mm per unit of t)
    # ... and the curve stays within the chordal tolerance of the chords
    pts = np.vstack([[0, 0, 10], on_curve])
    seg_d = []
    for q in dense:
        a, b = pts[:-1], pts[1:]
        t = np.clip(np.einsum("ij,ij->i", q - a, b - a) / np.maximum(np.einsum("ij,ij->i", b - a, b - a), 1e-300), 0, 1)
        seg_d.append(np.min(np.linalg.norm(a + t[:, None] * (b - a) - q, axis=1)))
    assert max(seg_d) <= 0.001 * 1.5
    assert np.allclose(tp.points[-1], [70, 0, 0])


def test_a_degree_one_spline_is_its_control_polygon():
    ctrl = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [2, 1, 1]]
    knots, degree = clamped_knots([1 / 3, 2 / 3, 1.0], len(ctrl))
    assert degree == 1
    pts = spline_chords(ctrl, knots, degree, 1e-6)
    for c in ctrl[1:]:
        assert min(math.dist(c, p) for p in pts) < 1e-12


@pytest.mark.parametrize(
    "body, code",
    [
        ("NURBS/\nKNOT/0.5,1.0\nCNTRL/1,0,0\n", "apt-nurbs"),  # 2 points and 1 interior knot: no B-spline
        ("NURBS/\nKNOT/0.5,0.4,1.0\nCNTRL/1,0,0\nCNTRL/2,0,0\nCNTRL/3,0,0\nCNTRL/4,0,0\nCNTRL/5,0,0\n", "apt-nurbs"),
        ("NURBS/\nKNOT/0.5,1.0\nCNTRL/1,0,0,0.5\nCNTRL/2,0,0\nCNTRL/3,0,0\n", "apt-nurbs"),  # rational
    ],
)
def test_bad_nurbs_are_refused(body, code):
    with pytest.raises(ParseError) as e:
        read(NX_HEAD + body + "GOTO/9,9,9\n")
    assert e.value.issues[0].code == code


def test_camworks_unit_circle_and_records_without_geometry():
    text = (
        "PARTNO/1\nUNIT/MM\nINSERT/[HOLDER=C40] 10mm BALL\nCUTTER/10.,5.,0,0,0,0,50.\nLOAD/TOOL,16\n"
        "CSI_SET_FLUTE_LENGTH/73.\nSELECT/TOOL,17\nCOOLNT/FLOOD\nSPINDL/3000,RPM,CLW\nTRNTYP/WORLD,0,0,0\n"
        "CSYS/1.,0,0,0,0,1.,0,0,0,0,1.,0\nRAPID/\nGOTO/10,0,5\nFEDRAT/300,MMPM\nGOTO/10,0,0\n"
        "CIRCLE/0,0,0,0,0,1.\nGOTO/0,10,0\nFINI\n"
    )
    tp = read_toolpath(text.encode(), format="apt")
    assert tp.tool_radius == 5.0 and tp.source_units == "mm"
    arc = tp.points[tp.line == 17]
    assert np.allclose(np.hypot(arc[:, 0], arc[:, 1]), 10) and np.allclose(arc[-1], [0, 10, 0])
    (warning,) = tp.warnings
    for name in ("INSERT (text)", "LOAD", "CSI_SET_FLUTE_LENGTH", "SELECT", "TRNTYP", "CSYS (identity)"):
        assert name in warning


@pytest.mark.parametrize(
    "record, code",
    [
        ("INSERT/G28 G91 Z0", "insert"),
        ("CSYS/0,1.,0,0,1.,0,0,0,0,0,1.,0", "transform"),
        ("CUTTER/10,2,1,2,0,0,50", "apt-tool"),  # a corner off (d/2 - r, r): not a cutter the check models
        ("CUTTER/6,1,0,1,5", "apt-tool"),  # a taper without its flute length
    ],
)
def test_what_apt_still_refuses(record, code):
    with pytest.raises(ParseError) as e:
        read_toolpath(f"UNITS/MM\nCUTTER/10,5\n{record}\nGOTO/0,0,0\nFINI\n".encode(), format="apt")
    assert e.value.issues[0].code == code and e.value.issues[0].line == 3


# ---------------------------------------------------------------- drilling cycles

CAMWORKS_HEAD = "PARTNO/1\nUNIT/MM\nCUTTER/6.5,0,3.25,1.952797,31.,0,105.\nRAPID/\nGOTO/10,20,25.\n"


def moves(tp, line):
    """The moves of a line: (x, y, z, rapid), to 1e-9 mm."""
    sel = tp.line == line
    return [(*np.round(p, 9).tolist(), bool(r)) for p, r in zip(tp.points[sel], tp.rapid[sel], strict=True)]


def exactly(expected):
    return [(*np.round(np.array(m[:3], float), 9).tolist(), m[3]) for m in expected]


def test_a_camworks_peck_cycle_makes_its_holes_first_peck_then_subpecks():
    text = CAMWORKS_HEAD + (
        "CYCLE/INIT\nCYCLE/DEEP2,FEDTO,9.,1STPECK,5.,SUBPECK,2.,MMPM,200.,RAPTO,3.,RTRCTO,30.\n"
        "GOTO/10,20,-5.\nGOTO/40,20,-5.\nCYCLE/OFF\nRAPID/\nGOTO/40,20,50.\nFINI\n"
    )
    tp = read_toolpath(text.encode(), format="apt")
    assert tp.tools[0].shape == "drill" and tp.tools[0].point_angle == pytest.approx(118)
    c = 0.254  # back down to this above the depth reached (cycles.PECK_CLEARANCE)
    # R plane -5 + 3 = -2, bottom -5 - 9 = -14, retract -5 + 30 = 25: pecks 5, 2, 2 then the rest
    expected = [(10, 20, 25, True), (10, 20, -2, True), (10, 20, -7, False)]
    for reached, depth in ((-7, -9), (-9, -11), (-11, -13), (-13, -14)):
        expected += [(10, 20, -2, True), (10, 20, reached + c, True), (10, 20, depth, False)]
    expected.append((10, 20, 25, True))
    assert moves(tp, 8) == exactly(expected)
    second = moves(tp, 9)
    assert second[0] == (40, 20, 25, True) and second[-1] == (40, 20, 25, True)
    assert min(p[2] for p in second) == pytest.approx(-14)
    assert np.all(tp.feed[(tp.line == 8) & ~tp.rapid] == 200.0)
    assert tp.points[-1].tolist() == [40, 20, 50]


def test_an_nx_cycle_with_a_negative_depth_and_an_automatic_retract():
    text = NX_HEAD.replace("BALL_MILL", "DRILLING_TOOL") + (
        "CYCLE/DRILL,CLEAR,3.0000,FEDTO,-10.0000,RTRCTO,AUTO,MMPM,250.0000\n"
        "GOTO/20.0000,0.0000,0.0000\nGOTO/30.0000,0.0000,-2.0000\nCYCLE/OFF\nEND-OF-PATH\n"
    )
    tp = read(text)
    # from (0, 0, 10): across at 10, down to the R plane 3, feed to -10, back to where the cycle began
    assert moves(tp, 11) == exactly([(20, 0, 10, True), (20, 0, 3, True), (20, 0, -10, False), (20, 0, 10, True)])
    assert moves(tp, 12) == exactly([(30, 0, 10, True), (30, 0, 1, True), (30, 0, -12, False), (30, 0, 10, True)])


def test_iso_keywordless_cycle_tapping_boring_and_chip_breaking():
    head = "UNITS/MM\nCUTTER/10,0\nFROM/0,0,20\n"
    # ISO 3592: depth 5, feed 100, clearance 2: the tool comes back to the R plane
    tp = read_toolpath((head + "CYCLE/DRILL,5,MMPM,100,2\nGOTO/10,0,0\nCYCLE/OFF\n").encode(), format="apt")
    assert moves(tp, 5) == exactly([(10, 0, 20, True), (10, 0, 2, True), (10, 0, -5, False), (10, 0, 2, True)])
    # a tap feeds out to the R plane before the rapid (as G84 on a Fanuc)
    tp = read_toolpath((head + "CYCLE/TAP,FEDTO,6,RAPTO,2,RTRCTO,10\nGOTO/10,0,0\n").encode(), format="apt")
    assert moves(tp, 5) == exactly(
        [(10, 0, 20, True), (10, 0, 2, True), (10, 0, -6, False), (10, 0, 2, False), (10, 0, 10, True)]
    )
    # NX's chip breaking: back off by the clearance only between pecks of STEP
    text = head + "CYCLE/DRILL,BRKCHP,STEP,2,RAPTO,1,FEDTO,-4.5\nGOTO/10,0,0\nCYCLE/OFF\n"
    tp = read_toolpath(text.encode(), format="apt")
    c = 0.254
    assert moves(tp, 5) == exactly(
        [(10, 0, 20, True), (10, 0, 1, True), (10, 0, -1, False), (10, 0, -1 + c, True), (10, 0, -3, False)]
        + [(10, 0, -3 + c, True), (10, 0, -4.5, False), (10, 0, 1, True)]
    )


def test_cycle_on_resumes_and_a_deep_cycle_without_pecks_is_one_feed_said_so():
    head = "UNITS/MM\nCUTTER/10,0\nFROM/0,0,20\n"
    text = head + "CYCLE/DRILL,DEEP,RAPTO,3,FEDTO,-8,MMPM,250\nGOTO/5,0,0\nCYCLE/OFF\nGOTO/5,0,30\nCYCLE/ON\n"
    tp = read_toolpath((text + "GOTO/15,0,0\nCYCLE/OFF\n").encode(), format="apt")
    assert moves(tp, 5) == exactly([(5, 0, 20, True), (5, 0, 3, True), (5, 0, -8, False), (5, 0, 3, True)])
    assert moves(tp, 9) == exactly([(15, 0, 30, True), (15, 0, 3, True), (15, 0, -8, False), (15, 0, 3, True)])
    assert any("line 4: a pecking cycle without its peck depth" in w for w in tp.warnings)


@pytest.mark.parametrize(
    "records, code, line",
    [
        ("CYCLE/BORE,BACK,FEDTO,5,RAPTO,2\n", "canned-cycle", 4),
        ("CYCLE/PUNCH,FEDTO,5,RAPTO,2\n", "canned-cycle", 4),
        ("CYCLE/DRILL,RAPTO,2\n", "canned-cycle", 4),  # no depth
        ("CYCLE/DRILL,FEDTO,5\n", "canned-cycle", 4),  # no clearance
        ("CYCLE/DRILL,5,2,7\n", "canned-cycle", 4),  # three bare numbers
        ("CYCLE/DRILL,FEDTO,x,RAPTO,2\n", "canned-cycle", 4),
        ("CYCLE/DRILL,FEDTO,5,RAPTO,2,RTRCTO,1\n", "canned-cycle", 4),  # retract below the R plane
        ("CYCLE/DRILL,FEDTO,5,RAPTO\n", "canned-cycle", 4),
        ("CYCLE/ON\n", "canned-cycle", 4),
        ("CYCLE/OFF,NOW\n", "canned-cycle", 4),
        ("CYCLE/DRILL,FEDTO,5,RAPTO,2\nCIRCLE/0,0,0,0,0,1,5\nGOTO/5,0,0\n", "canned-cycle", 5),
        ("CUTCOM/LEFT\nGOTO/1,0,0\nCUTCOM/OFF\n", "cutter-compensation", 4),  # contour or tool path? said how to say
    ],
)
def test_what_a_cycle_refuses(records, code, line):
    with pytest.raises(ParseError) as e:
        read_toolpath(f"UNITS/MM\nCUTTER/10,0\nFROM/0,0,20\n{records}GOTO/9,9,0\n".encode(), format="apt")
    assert (e.value.issues[0].code, e.value.issues[0].line) == (code, line)


# ---------------------------------------------------------------- MSYS: the machine frame


def _in_machine(p, origin, angle):
    """A part-frame point in a machine frame turned by `angle` about Z at `origin`."""
    c, s = math.cos(angle), math.sin(angle)
    d = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]]
    return [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]


@settings(max_examples=25, deadline=None)
@given(
    st.floats(-math.pi, math.pi),
    st.tuples(*[st.floats(-300, 300)] * 3),
)
def test_a_path_in_a_machine_frame_is_read_where_the_part_is(angle, origin):
    """The same moves written in the part's frame and in a machine frame turned about Z and
    shifted (MSYS) read to the same points: lines, CIRCLE arcs, NURBS, GODLTA and a cycle."""
    moves_ = [("GOTO", [0, 0, 20]), ("GOTO", [10, 0, 5]), ("CIRCLE", [0, 0, 5]), ("GOTO", [0, 10, 5])]
    moves_ += [("NURBS", [[5, 15, 4], [10, 20, 3], [20, 20, 2], [30, 10, 1]]), ("GODLTA", [1, 2, -1])]
    moves_ += [("CYCLE", [40, 40, 0])]

    def program(f, vec, msys):
        out = [NX_HEAD.split("MSYS")[0] + msys + "\n$$ centerline data\nFEDRAT/MMPM,250.0\n"]
        for kind, v in moves_:
            if kind == "GOTO":
                out.append("GOTO/{!r},{!r},{!r}".format(*f(v)))
            elif kind == "CIRCLE":
                out.append("CIRCLE/{!r},{!r},{!r},{!r},{!r},{!r},10".format(*f(v), *vec([0, 0, 1])))
            elif kind == "NURBS":
                out += ["NURBS/", "KNOT/0.5,1.0"] + ["CNTRL/{!r},{!r},{!r}".format(*f(c)) for c in v]
            elif kind == "GODLTA":
                out.append("GODLTA/{!r},{!r},{!r}".format(*vec(v)))
            else:
                out += ["CYCLE/DRILL,FEDTO,-3,RAPTO,2,RTRCTO,10", "GOTO/{!r},{!r},{!r}".format(*f(v)), "CYCLE/OFF"]
        return "\n".join(out) + "\nEND-OF-PATH\n"

    c, s = math.cos(angle), math.sin(angle)
    part = read(program(lambda p: p, lambda v: v, "MSYS/0,0,0,1,0,0,0,1,0"))
    msys = f"MSYS/{origin[0]!r},{origin[1]!r},{origin[2]!r},{c!r},{s!r},0,{-s!r},{c!r},0"
    machine = read(program(lambda p: _in_machine(p, origin, angle), lambda v: _in_machine(v, (0, 0, 0), angle), msys))
    assert len(part) == len(machine)
    np.testing.assert_allclose(machine.points, part.points, atol=1e-9)
    assert (machine.rapid == part.rapid).all()


def test_cutcom_as_the_wear_only_keeps_the_cl_points_and_says_so():
    """CUTCOM/LEFT over CL points that are the tool's path already (the CAM's own compensation,
    CUTCOM for the control's wear): with cutter_comp=wear the path is the points, with a warning;
    without it the refusal names that choice."""
    text = (
        "UNITS/MM\nCUTTER/10\nFROM/0,0,10\nGOTO/0,0,0\nCUTCOM/LEFT\nGOTO/10,0,0\nGOTO/10,10,0\nCUTCOM/OFF\nGOTO/0,0,0\n"
    )
    with pytest.raises(ParseError) as e:
        read_toolpath(text.encode(), format="apt")
    assert e.value.issues[0].code == "cutter-compensation" and "cutter_comp=wear" in e.value.issues[0].message
    tp = read_toolpath(text.encode(), format="apt", radii=CompRadii(mode="wear"))
    assert tp.points.tolist() == [[0, 0, 10], [0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 0, 0]]
    assert any("CUTCOM taken as the wear only" in w for w in tp.warnings)
    with pytest.raises(ParseError):  # a wear the check would have to simulate
        read_toolpath(text.encode(), format="apt", radii=CompRadii(mode="wear", wear=0.05))
