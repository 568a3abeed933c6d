"""The checking means on the real kernel: fast kernels against their slow twins (OpenCascade,
brute force) and against closed-form answers."""

import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
from OCP.BRepExtrema import BRepExtrema_DistShapeShape

from cad import occ
from cad.export import mesh
from cad.layout import TestPartParams, _blend_radii, layout
from service.check.params import Band, CheckParams
from service.check.report import summarize
from service.check.run import EXCESS, GOUGE, IN_BAND, STATUSES, UNREACHABLE, run_check
from service.errors import ParameterError
from service.geometry.grid import grid_axes
from service.geometry.kernels.capsule import capsule_low, shadow_on_row
from service.geometry.kernels.project import nearest_seed, nearest_seed_reference
from service.geometry.kernels.zbuffer import zbuffer, zbuffer_reference
from service.geometry.nominal import nominal_part
from service.geometry.projection import project_reference
from service.toolpath.generate import zigzag
from service.toolpath.model import Toolpath

R = 5.0


def cloud(n: int, seed: int) -> np.ndarray:
    """Points around the test part: half uniform in its box grown by 10 mm, half within
    0.5 mm of its surface (near faces, edges and vertices)."""
    from cad.testpart import build_testpart

    rng = np.random.default_rng(seed)
    m = mesh(build_testpart(TestPartParams(R)), 0.05, 10.0)
    near = m.vertices[rng.integers(0, len(m.vertices), n - n // 2)] + rng.normal(0, 0.25, (n - n // 2, 3))
    far = np.column_stack([rng.uniform(-10, 210, n // 2), rng.uniform(-10, 210, n // 2), rng.uniform(-50, 25, n // 2)])
    return np.vstack([far, near])


def _twin_chunk(pts):
    part = nominal_part(TestPartParams(R))
    slow = project_reference(part.projector.faces, part.part.shape, pts, part.projector.fs.box)
    return slow.e, slow.face


N_TWIN = 100_000


def test_projection_agrees_with_opencascade(part):
    """100 000 seeded points: distance to 1e-9 mm, same sign, same nearest face (or a tie)."""
    pts = cloud(N_TWIN, seed=12345)
    fast = part.projector.project(pts)
    chunks = np.array_split(pts, 16)
    with ProcessPoolExecutor(max_workers=2) as pool:
        parts = list(pool.map(_twin_chunk, chunks))
    e_slow = np.concatenate([p[0] for p in parts])
    f_slow = np.concatenate([p[1] for p in parts])
    d = np.abs(fast.e - e_slow)
    assert d.max() < 1e-9, f"worst {d.max()} at {pts[np.argmax(d)]}"
    clear = np.abs(e_slow) > 1e-7  # the classifier says ON within its tolerance
    assert (np.sign(fast.e[clear]) == np.sign(e_slow[clear])).all()
    differ = np.nonzero(fast.face != f_slow)[0]
    for i in differ:  # a tie: both faces hold a nearest point (a shared edge or vertex)
        v = BRepBuilderAPI_MakeVertex(occ.pnt(pts[i])).Vertex()
        d_fast_face = BRepExtrema_DistShapeShape(v, part.projector.faces[fast.face[i]]).Value()
        assert d_fast_face == pytest.approx(abs(e_slow[i]), abs=1e-9), (pts[i], fast.face[i], f_slow[i])
    assert fast.exact_by_occ.mean() < 0.02  # the kernel itself settles nearly all points


def test_projection_near_every_bspline_edge_agrees_with_opencascade(part):
    """The kernel's nearest point on a B-spline edge starts from a few samples along it:
    points scattered at 0.01, 0.3 and 2 mm around every such edge, against OpenCascade."""
    from cad.kinds import E_CIRCLE, E_LINE
    from service.geometry.kernels.nurbs import curve_derivs

    fs = part.projector.fs
    rng = np.random.default_rng(7)
    pts = []
    for e in np.nonzero((fs.edge_kind != E_LINE) & (fs.edge_kind != E_CIRCLE))[0]:
        cid, t0, t1 = int(fs.edge_geo[e, 0]), fs.edge_geo[e, 1], fs.edge_geo[e, 2]
        for t in rng.uniform(t0, t1, 12):
            C = curve_derivs(cid, t, fs.nc_int, fs.nc_knots, fs.nc_poles)[0]
            pts.append(C + rng.normal(0, 1.0, 3) * rng.choice([0.01, 0.3, 2.0]))
    pts = np.array(pts)
    assert len(pts) >= 100
    fast = part.projector.project(pts)
    slow = project_reference(part.projector.faces, part.part.shape, pts, fs.box)
    assert np.abs(fast.e - slow.e).max() < 1e-9
    assert (np.sign(fast.e) == np.sign(slow.e)).all()


def test_projection_closed_forms(part):
    # above the flat block top, far from features: e is the height
    pts = np.array([[5.0, 100.0, z] for z in (0.5, 0.01, 1e-6, -0.02, -3.0)])
    res = part.projector.project(pts)
    assert res.e == pytest.approx(pts[:, 2], abs=1e-12)
    assert all(part.face_ids[f] == "block:top" for f in res.face)
    # the dome's sphere: e = |Q - c| - Rs along rays through the cap
    x0, y0, x1, y1 = layout(R)["normal.blend"]
    c = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 2 * R - 4 * R])
    rng = np.random.default_rng(7)
    dirs = rng.normal(0, 1, (200, 3))
    dirs[:, 2] = np.abs(dirs[:, 2]) + 4  # near the top of the cap
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    r = 4 * R + rng.uniform(-2, 3, 200)
    q = c + r[:, None] * dirs
    res = part.projector.project(q)
    assert res.e == pytest.approx(r - 4 * R, abs=1e-12)
    assert all(part.face_ids[f] == "normal.blend:cap" for f in res.face)
    # the small groove's cylinder: e = r0 - |Q - axis| from inside the groove (material outside)
    gx0, gy0, gx1, gy1 = layout(R)["groove.small"]
    ax = (gx0 + gx1) / 2
    ang = rng.uniform(math.pi * 1.1, math.pi * 1.9, 100)
    rad = rng.uniform(0.5, 2.8, 100)
    q = np.column_stack([ax + rad * np.cos(ang), rng.uniform(gy0 + 5, gy1 - 5, 100), rad * np.sin(ang)])
    res = part.projector.project(q)
    assert res.e == pytest.approx(0.6 * R - rad, abs=1e-12)


def test_capsule_closed_form_against_brute_force():
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 15, (14, 3))
    b = a + rng.normal(0, 4, (14, 3))
    b[0, :2] = a[0, :2]  # vertical
    b[1, 2] = a[1, 2]  # horizontal
    b[2] = a[2]  # a ball at rest
    b[3] = a[3] + np.array([1e-7, 0, 3])  # nearly vertical
    xs = np.arange(-2, 17.01, 0.75)
    ys = np.arange(-2, 17.01, 0.75)
    zf, zr, sf, sr, pairs = zbuffer(a, b, np.zeros(len(a), bool), R, xs[0], ys[0], 0.75, len(xs), len(ys))
    brute = zbuffer_reference(a, b, R, xs, ys)
    fin = np.isfinite(brute)
    assert (np.isfinite(zf) == fin).all()
    assert np.abs(zf[fin] - brute[fin]).max() < 1e-9
    assert pairs > 0


def _d2_of_opencascade(s, u: float, v: float) -> np.ndarray:
    from OCP.gp import gp_Pnt, gp_Vec

    P, vs = gp_Pnt(), [gp_Vec() for _ in range(5)]
    s.D2(u, v, P, *vs)
    Su, Sv, Suu, Svv, Suv = (np.array([w.X(), w.Y(), w.Z()]) for w in vs)
    return np.array([[[P.X(), P.Y(), P.Z()], Sv, Svv], [Su, Suv, Su * 0], [Suu, Su * 0, Su * 0]])


def test_the_nearest_seed_is_the_full_scans(part):
    """The projection's Newton starts at the nearest seed of a B-spline face: found through
    the seeds' blocks, it is the one a scan of every seed finds (the first of equals), for
    points all around each face, on its seeds themselves and on the midpoints of neighbours
    (ties)."""
    nurbs = part.projector.nurbs
    rng = np.random.default_rng(7)
    assert nurbs.s_seed.shape[0] > 0
    for sid in range(nurbs.s_seed.shape[0]):
        seeds, blocks = nurbs.s_seed[sid], nurbs.s_block[sid]
        xyz = seeds[:, 2:5]
        lo, hi = xyz.min(axis=0) - 5.0, xyz.max(axis=0) + 5.0
        qs = [rng.uniform(lo, hi) for _ in range(3000)] + list(xyz) + list(0.5 * (xyz[1:] + xyz[:-1]))
        for q in qs:
            q = np.ascontiguousarray(q, float)
            assert nearest_seed(q, seeds, blocks) == nearest_seed_reference(q, seeds)


def test_bspline_derivatives_agree_with_opencascade(part):
    """surface_derivs (S and its derivatives to order 2) against OpenCascade's D2 on every
    B-spline face of the part (single Bezier patches: the Bernstein path), on copies of them
    with knots inserted (several spans: the general recurrence) and on rational copies (a
    weight changed), at parameters inside and just outside each face's UV box."""
    from OCP.BRepTools import BRepTools

    from cad.faces import _bspline_surface, _pack_surface
    from cad.kinds import NURBS
    from service.geometry.kernels.nurbs import surface_derivs

    rng = np.random.default_rng(3)
    tried = 0
    for f in np.nonzero(part.projector.surf.kind == NURBS)[0]:
        face = part.projector.faces[f]
        base = _bspline_surface(face)
        u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
        spans = base.Copy()
        spans.InsertUKnot(u0 + 0.37 * (u1 - u0), 1, 1e-12)
        spans.InsertVKnot(v0 + 0.61 * (v1 - v0), 1, 1e-12)
        weighted = spans.Copy()
        weighted.SetWeight(2, 2, 1.7)
        for s in (base, spans, weighted):
            ns_int, ns_knots, ns_poles, seeds = [], [], [], []
            _pack_surface(s, face, ns_int, ns_knots, ns_poles, seeds)
            ints, knots = np.array(ns_int, np.int64), np.array(ns_knots, np.float64)
            poles = np.array(ns_poles, np.float64).reshape(-1, 4)
            for _ in range(40):
                u = rng.uniform(u0 - 0.02 * (u1 - u0), u1 + 0.02 * (u1 - u0))
                v = rng.uniform(v0 - 0.02 * (v1 - v0), v1 + 0.02 * (v1 - v0))
                u, v = min(max(u, s.Bounds()[0]), s.Bounds()[1]), min(max(v, s.Bounds()[2]), s.Bounds()[3])
                got = surface_derivs(0, u, v, ints, knots, poles)
                want = _d2_of_opencascade(s, u, v)
                scale = 1.0 + np.abs(want).max()
                for i, j in ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)):
                    assert np.abs(got[i, j] - want[i, j]).max() < 1e-9 * scale, (f, i, j, u, v)
                tried += 1
        assert spans.NbUKnots() > base.NbUKnots() and weighted.IsURational()
    assert tried >= 6 * 3 * 40


def test_zbuffer_on_a_zigzag_against_brute_force():
    """Passes along X on the grid's rows and columns (the shadows' ends fall on grid
    points exactly), with slopes, against the brute force."""
    xs = np.arange(0, 30.01, 0.5)
    ys = np.arange(0, 20.01, 0.5)
    pts = [(x, y, 3 + 0.1 * x + (y % 2)) for y in np.arange(0, 20.01, 2.5) for x in (0.0, 7.5, 15.0, 30.0)]
    a, b = np.array(pts[:-1]), np.array(pts[1:])
    zf, _, _, _, _ = zbuffer(a, b, np.zeros(len(a), bool), R, 0.0, 0.0, 0.5, len(xs), len(ys))
    brute = zbuffer_reference(a, b, R, xs, ys)
    fin = np.isfinite(brute)
    assert (np.isfinite(zf) == fin).all() and np.abs(zf[fin] - brute[fin]).max() < 1e-9


def test_the_columns_visited_hold_every_point_the_capsule_reaches():
    """shadow_on_row (the columns the Z-buffer visits on a row) against the capsule itself,
    sampled along the row: axis-aligned, degenerate and sloped segments."""
    rng = np.random.default_rng(5)
    xs = np.linspace(-10, 10, 801)
    for _ in range(1500):
        ax, ay, bx, by = rng.uniform(-5, 5, 4)
        kind = rng.integers(4)
        if kind == 0:
            by = ay
        elif kind == 1:
            bx = ax
        elif kind == 2:
            bx, by = ax, ay
        r, y = rng.uniform(0.5, 3), rng.uniform(-9, 9)
        lo, hi = shadow_on_row(y, ax, ay, bx, by, r)
        reached = np.isfinite([capsule_low(x, y, ax, ay, 1.0, bx, by, rng.uniform(-3, 3), r) for x in xs])
        if reached.any():
            assert lo <= xs[reached].min() and xs[reached].max() <= hi
            assert hi - lo <= 2 * r + math.hypot(bx - ax, by - ay) + 1e-6


def test_capsule_low_on_simple_cases():
    # horizontal segment at height 10: the lowest point under its axis is 10 - R
    assert capsule_low(5.0, 0.0, 0, 0, 10, 10, 0, 10, R) == pytest.approx(10 - R)
    # 3 mm to the side: 10 - sqrt(R^2 - 9)
    assert capsule_low(5.0, 3.0, 0, 0, 10, 10, 0, 10, R) == pytest.approx(10 - 4.0)
    assert capsule_low(5.0, 5.5, 0, 0, 10, 10, 0, 10, R) == math.inf


def test_rapid_and_feed_are_kept_apart():
    a = np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 20.0]])
    b = np.array([[10.0, 0.0, 10.0], [10.0, 0.0, 20.0]])
    zf, zr, sf, sr, _ = zbuffer(a, b, np.array([False, True]), R, 0.0, 0.0, 1.0, 11, 1)
    assert zf[0, 5] == pytest.approx(5.0) and zr[0, 5] == pytest.approx(15.0)


def _path(pts, reference="tip", rapid=None):
    pts = np.asarray(pts, float)
    n = len(pts)
    return Toolpath(
        pts,
        np.zeros(n, bool) if rapid is None else rapid,
        np.full(n, 1000.0),
        np.arange(1, n + 1),
        np.zeros(n, bool),
        reference=reference,
    )


def plane_zigzag(x0, x1, y0, y1, z, s, dx=1.0):
    pts = []
    for k, y in enumerate(np.arange(y0, y1 + 1e-9, s)):
        xs = np.arange(x0, x1 + 1e-9, dx)
        pts += [[x, y, z] for x in (xs if k % 2 == 0 else xs[::-1])]
    return pts


@pytest.mark.parametrize("s", [0.5, 1.0])
def test_scallop_on_a_plane_is_the_closed_form(part, s):
    tp = _path(plane_zigzag(-4, 20, -3, 12, 0.0, s))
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
    tp = _path(pts, reference="center")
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
    deep = _path(exact.points - np.array([0, 0, 0.05]))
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
    tp = _path(plane_zigzag(0, 10, 0, 4, 0.0, 0.5))
    res = run_check(tp, CheckParams(R, grid_step=0.5, window=(0, 0, 40, 10)), part)
    far = res.xs[res.ij[:, 1]] > 10 + R + 0.5
    assert (res.status[far] == STATUSES.index("uncut")).all()
    assert np.isnan(res.e[far]).all()


def test_a_rapid_through_the_material_is_reported(part):
    pts = plane_zigzag(0, 10, 0, 4, 0.0, 0.5) + [[10, 20, 0.0], [30, 20, -1.0]]
    rapid = np.zeros(len(pts), bool)
    rapid[-1] = True
    res = run_check(_path(pts, rapid=rapid), CheckParams(R, grid_step=0.5, window=(0, 0, 40, 30)), part)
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
    rs, rt, rho = _blend_radii(R)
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
