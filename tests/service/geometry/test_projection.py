"""The exact projection (service.geometry.projection, kernels/project.py) against OpenCascade's
distance and closed forms: the signed distance e, its face and its normal; the B-spline
evaluation and the nearest seed against their twins."""

import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
from OCP.BRepExtrema import BRepExtrema_DistShapeShape

from cad import occ
from cad.export import mesh
from cad.layout import TestPartParams, layout
from service.geometry.kernels.project import nearest_seed, nearest_seed_reference
from service.geometry.nominal import nominal_part
from service.geometry.projection import project_reference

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


def _d2_of_opencascade(s, u: float, v: float) -> np.ndarray:
    from OCP.gp import gp_Pnt, gp_Vec

    P, vs = gp_Pnt(), [gp_Vec() for _ in range(5)]
    s.D2(u, v, P, *vs)
    Su, Sv, Suu, Svv, Suv = (np.array([w.X(), w.Y(), w.Z()]) for w in vs)
    return np.array([[[P.X(), P.Y(), P.Z()], Sv, Svv], [Su, Suv, Su * 0], [Suu, Su * 0, Su * 0]])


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

    from cad.faces import bspline_surface, pack_surface
    from cad.kinds import NURBS
    from service.geometry.kernels.nurbs import surface_derivs

    rng = np.random.default_rng(3)
    tried = 0
    for f in np.nonzero(part.projector.surf.kind == NURBS)[0]:
        face = part.projector.faces[f]
        base = bspline_surface(face)
        u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
        spans = base.Copy()
        spans.InsertUKnot(u0 + 0.37 * (u1 - u0), 1, 1e-12)
        spans.InsertVKnot(v0 + 0.61 * (v1 - v0), 1, 1e-12)
        weighted = spans.Copy()
        weighted.SetWeight(2, 2, 1.7)
        for s in (base, spans, weighted):
            ns_int, ns_knots, ns_poles, seeds = [], [], [], []
            pack_surface(s, face, ns_int, ns_knots, ns_poles, seeds)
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
