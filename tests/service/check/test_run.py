"""A check on the real kernel (service.check.run): scallops and offsets in closed form,
gouges where the path plunges, what the ball cannot reach, what is left uncut, rapids
through the material, the band, the grid, the nominal heights."""

import math

import numpy as np
import pytest

from cad.layout import blend_radii, layout
from service.check.params import Band, CheckParams
from service.check.report import summarize
from service.check.run import run_check
from service.check.statuses import EXCESS, GOUGE, IN_BAND, STATUSES, UNREACHABLE
from service.errors import ParameterError
from service.geometry.grid import grid_axes
from service.toolpath.generate.drop_zigzag import zigzag
from tests.helpers.toolpaths import path_of, plane_zigzag

R = 5.0


@pytest.mark.parametrize("s", [0.5, 1.0])
def test_scallop_on_a_plane_is_the_closed_form(part, s):
    tp = path_of(plane_zigzag(-4, 20, -3, 12, 0.0, s))
    res = run_check(tp, CheckParams(R, grid_step=s / 20, window=(2, 2, 8, 6)), part)
    ev = ~np.isnan(res.e)
    assert ev.all()
    expected = R - math.sqrt(R * R - s * s / 4)
    assert res.e.max() == pytest.approx(expected, abs=1e-6)
    assert res.e.min() == pytest.approx(0.0, abs=1e-9)
    assert (res.status == (EXCESS if expected > 0.02 else IN_BAND)).sum() >= 1


def test_drop_cutter_on_the_sphere_shifted_along_the_normal(part):
    """CL points of an exact drop-cutter on the dome's sphere, moved out by delta along the
    normal: every deviation on the cap is delta, plus at most the (small) scallop."""
    delta = 0.03
    x0, y0, x1, y1 = layout(R)["normal.blend"]
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    zc = 2 * R - 4 * R
    rho_max = 6.0  # stay on the cap, far from the torus
    pts = []
    s = 0.2
    for k, y in enumerate(np.arange(cy - rho_max - 6, cy + rho_max + 6 + 1e-9, s)):
        xs = np.arange(cx - rho_max - 6, cx + rho_max + 6 + 1e-9, s)
        for x in xs if k % 2 == 0 else xs[::-1]:
            rho2 = (x - cx) ** 2 + (y - cy) ** 2
            pts.append([x, y, zc + math.sqrt((4 * R + R + delta) ** 2 - rho2)])
    tp = path_of(pts, reference="center")
    res = run_check(
        tp, CheckParams(R, grid_step=0.1, window=(cx - rho_max, cy - rho_max, cx + rho_max, cy + rho_max)), part
    )
    on_cap = part.face_ids[res.face] == "normal.blend:cap"
    inner = np.hypot(res.xs[res.ij[:, 1]] - cx, res.ys[res.ij[:, 0]] - cy) < rho_max
    m = on_cap & inner
    assert m.sum() > 5000
    # the CL polygon is a chord of the offset sphere: between CL points s apart it dips by
    # s^2 / 8 rho, rho the radius of the sphere's section along the pass (>= its value at
    # the outermost pass)
    rho_min = math.sqrt((4 * R + R + delta) ** 2 - (rho_max + 6) ** 2)
    chord = s * s / (8 * rho_min)
    assert res.e[m].min() >= delta - chord - 1e-9
    assert np.median(res.e[m]) == pytest.approx(delta, abs=chord)
    scallop_flat = R - math.sqrt(R * R - s * s / 4)  # an upper bound of the convex scallop
    assert res.e[m].max() <= delta + scallop_flat
    assert (res.status[m] == EXCESS).all()  # delta = 0.03 > the band's 0.02


def test_a_path_plunged_too_deep_gouges_that_face_only(part):
    x0, y0, x1, y1 = layout(R)["sharp.block"]
    # passes on grid lines, so that grid points lie right under them
    w = (math.ceil(x0 + R + 0.5), math.ceil(y0 + R + 0.5), math.floor(x1 - R - 0.5), math.floor(y1 - R - 0.5))
    exact = zigzag(part, R, 0.5, 0.5, window=w, reference="tip")
    assert exact.points[:, 2] == pytest.approx(3 * R, abs=1e-9)  # drop-cutter on the top
    deep = path_of(exact.points - np.array([0, 0, 0.05]))
    res = run_check(deep, CheckParams(R, grid_step=0.1, window=(w[0], w[1], w[2], w[3])), part)
    assert (part.face_ids[res.face] == "sharp.block:top").all()
    assert (res.status == GOUGE).all()
    assert res.e.min() == pytest.approx(-0.05, abs=1e-9)
    assert res.e.max() <= -0.05 + (R - math.sqrt(R * R - 0.0625)) + 1e-9
    rep = summarize(res)
    assert rep["failing"]["faces"] == ["sharp.block:top"]
    assert rep["verdict"] == "not_certified"
    assert rep["summary"]["largest_gouge"] == pytest.approx(0.05, abs=1e-9)


def test_small_groove_and_under_the_overhang_are_unreachable(part):
    gx0, gy0, gx1, gy1 = layout(R)["groove.small"]
    w = (gx0 - 3 * R, gy0 + 2 * R, gx1 + 3 * R, gy1 - 2 * R)
    tp = zigzag(part, R, 0.5, 0.1, window=w)
    res = run_check(tp, CheckParams(R, grid_step=0.1, window=(gx0 - 1, gy0 + 3 * R, gx1 + 1, gy1 - 3 * R)), part)
    groove = part.face_ids[res.face] == "groove.small:bottom"
    assert groove.sum() > 1000
    out = groove & (res.status != IN_BAND)
    assert out.sum() > 0 and (res.status[out] == UNREACHABLE).all()
    assert not (res.status == GOUGE).any()
    # the undercut: the overhang and the block top under it
    ux0, uy0, ux1, uy1 = layout(R)["undercut"]
    w = (ux1 - 2 * R, uy0 + 2 * R, ux1 + 2 * R, uy1 - 2 * R)
    tp = zigzag(part, R, 0.5, 0.1, window=w)
    res = run_check(tp, CheckParams(R, grid_step=0.1, window=(ux1 - R, uy0 + 2.5 * R, ux1 + R, uy1 - 2.5 * R)), part)
    fid = part.face_ids[res.face]
    base = ux0 + 6 * R  # foot of the overhang on the block top
    under = ((fid == "block:top") & (res.xs[res.ij[:, 1]] < ux1 + R)) | (fid == "undercut:overhang")
    assert under.sum() > 100
    assert (res.status[under & (res.e > 0.02)] == UNREACHABLE).all()
    assert (res.status[under & (res.e > 0.02)] == UNREACHABLE).sum() > 100
    assert not (res.status == GOUGE).any()
    assert (res.xs >= base - 2 * R).all()


def test_uncut_points_stay_at_the_stock_top(part):
    tp = path_of(plane_zigzag(0, 10, 0, 4, 0.0, 0.5))
    res = run_check(tp, CheckParams(R, grid_step=0.5, window=(0, 0, 40, 10)), part)
    far = res.xs[res.ij[:, 1]] > 10 + R + 0.5
    assert (res.status[far] == STATUSES.index("uncut")).all()
    assert np.isnan(res.e[far]).all()


def test_a_rapid_through_the_material_is_reported(part):
    pts = plane_zigzag(0, 10, 0, 4, 0.0, 0.5) + [[10, 20, 0.0], [30, 20, -1.0]]
    rapid = np.zeros(len(pts), bool)
    rapid[-1] = True
    res = run_check(path_of(pts, rapid=rapid), CheckParams(R, grid_step=0.5, window=(0, 0, 40, 30)), part)
    assert res.rapid_cuts and res.rapid_cuts[0]["line"] == len(pts)
    assert res.rapid_cuts[0]["depth"] > 0.5


def test_band_forms():
    assert Band.from_params() == Band(-0.01, 0.02, "cam")
    assert Band.from_params(chordal=0.02, scallop=0.005) == Band(-0.02, 0.025, "cam")
    assert Band.from_params(lower=-0.1, upper=0.05) == Band(-0.1, 0.05, "explicit")
    assert Band.from_params(iso_t=0.04) == Band(-0.02, 0.02, "iso")  # total width t, centred
    for bad in (
        dict(lower=0.1, upper=0.2),
        dict(lower=-0.1),
        dict(iso_t=-1),
        dict(chordal=0.01, iso_t=0.1),
        dict(chordal=float("nan")),
        dict(chordal=0, scallop=0),
    ):
        with pytest.raises(ParameterError):
            Band.from_params(**bad)


def test_grids_of_different_steps_nest(part):
    xa, ya = grid_axes(part.box, 0.5)
    xb, yb = grid_axes(part.box, 0.1)
    assert xa[0] == 0.0 and ya[0] == 0.0
    assert np.isin(np.round(xa, 9), np.round(xb, 9)).all() and np.isin(np.round(ya, 9), np.round(yb, 9)).all()


def test_drop_cutter_enters_the_tangent_slot(part):
    gx0, gy0, gx1, gy1 = layout(R)["groove.tangent"]
    z = part.drop(np.array([(gx0 + gx1) / 2]), np.array([(gy0 + gy1) / 2]), R)
    assert z[0] == pytest.approx(-1.5 * R + R, abs=1e-9)  # the ball sits on the bottom


def test_nominal_heights(part):
    x0, y0, x1, y1 = layout(R)["normal.blend"]
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    rs, rt, rho = blend_radii(R)
    xs = np.array([cx, cx + 3.0, 1.0])
    zn, fn, nn = part.nominal(xs, np.array([cy]))
    assert zn[0, 0] == pytest.approx(2 * R)
    assert zn[0, 1] == pytest.approx(2 * R - rs + math.sqrt(rs * rs - 9.0))
    assert zn[0, 2] == pytest.approx(0.0)
    gx0, gy0, gx1, gy1 = layout(R)["groove.small"]
    zn, fn, nn = part.nominal(np.array([(gx0 + gx1) / 2]), np.array([(gy0 + gy1) / 2]))
    assert zn[0, 0] == pytest.approx(-0.6 * R)
    # the undercut's top hangs over the block top: the top is the highest point there
    ux0, uy0, ux1, uy1 = layout(R)["undercut"]
    zn, fn, nn = part.nominal(np.array([ux1 - 0.5]), np.array([(uy0 + uy1) / 2]))
    assert zn[0, 0] == pytest.approx(3 * R) and part.face_ids[fn[0, 0]] == "undercut:top"


def test_the_shade_of_a_plane_is_its_closed_form():
    """n · l of a tilted plane z = a x + b y against the light at the render's azimuth and
    elevation; a flat floor is lit by sin(elevation)."""
    import math

    from service.check.render import AZIMUTH_DEG, ELEVATION_DEG, shade

    y, x = np.mgrid[0:20, 0:30] * 0.5
    az, el = math.radians(AZIMUTH_DEG), math.radians(ELEVATION_DEG)
    light = np.array([math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)])
    for a, b in [(0.0, 0.0), (0.3, -0.2), (-0.5, 0.4)]:
        n = np.array([-a, -b, 1.0]) / math.sqrt(a * a + b * b + 1)
        got = shade(a * x + b * y, 0.5)
        assert np.allclose(got, max(0.0, float(n @ light)), atol=1e-12)
    assert np.allclose(shade(np.zeros((5, 5)), 1.0), math.sin(el))
    # a slope rising away from the north-west light faces it: lit; the opposite slope is dark
    assert shade(0.5 * x - 0.5 * y, 0.5).mean() > 0.8 and shade(-0.5 * x + 0.5 * y, 0.5).max() == 0.0
