"""APT CLDATA as NX and CAMWorks write it: NURBS CL curves, UNIT/MM, six-number CIRCLE,
records without geometry, INSERT text and code. Files written here in the posts' style."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from service.errors import ParseError
from service.toolpath.formats import read_toolpath
from service.toolpath.formats.splines import _point, clamped_knots, spline_chords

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
    dense = np.array([_point(t, ctrl, knots, degree) for t in ts])
    # every chord point is a point of the curve (its parameter found by a bounded 1D search)...
    for p in on_curve:
        i = int(np.argmin(np.linalg.norm(dense - p, axis=1)))
        lo, hi = ts[max(i - 1, 0)], ts[min(i + 1, len(ts) - 1)]
        best = minimize_scalar(
            lambda t, p=p: math.dist(_point(t, ctrl, knots, degree), p),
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
