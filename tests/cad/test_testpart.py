"""The test part on the real kernel: validity, features, surface kinds, labels, errors."""

import math
from itertools import pairwise

import pytest
from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Surface
from OCP.BRepExtrema import BRepExtrema_DistShapeShape
from OCP.BRepLProp import BRepLProp_SLProps
from OCP.BRepTools import BRepTools
from OCP.Geom import Geom_BSplineSurface
from OCP.gp import gp_Pnt, gp_Vec

from cad import occ
from cad.errors import CadError
from cad.layout import FEATURES, GAP_WIDTHS, OVERLAP_RISE, TestPartParams, blend_radii, layout
from cad.pieces import pieces
from cad.testpart import build_surface_model, build_testpart

R = 5.0


def test_one_valid_solid(part):
    assert part.is_solid
    assert part.shape.ShapeType().name == "TopAbs_SOLID"
    assert occ.is_valid(part.shape)
    # volume: the block plus what the features add, less what they cut; bounded by the
    # block and the block + the features' footprints at their full heights
    assert 200 * 200 * 40 * 0.99 < occ.volume(part.shape) < 200 * 200 * 40 * 1.2


def test_every_face_has_exactly_one_label(part):
    shape_faces = occ.faces(part.shape)
    assert len(shape_faces) == len(part.faces) == len(part.labels)
    ids = [lab.id for lab in part.labels]
    assert len(set(ids)) == len(ids)
    # the labelled faces are exactly the faces of the solid
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp
    from OCP.TopTools import TopTools_IndexedMapOfShape

    fmap = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(part.shape, TopAbs_FACE, fmap)
    assert sorted(fmap.FindIndex(f) for f in part.faces) == list(range(1, len(shape_faces) + 1))
    for lab in part.labels:
        assert lab.id.startswith(f"{lab.feature}:{lab.role}")


def test_every_feature_is_present(part):
    present = {lab.feature for lab in part.labels}
    assert present == {f.id for f in FEATURES}


def test_two_builds_give_the_same_labels_in_the_same_order(part):
    again = build_testpart.__wrapped__(TestPartParams(R))
    assert [lab.id for lab in again.labels] == [lab.id for lab in part.labels]
    assert [lab.kind for lab in again.labels] == [lab.kind for lab in part.labels]
    for a, b in zip(part.faces, again.faces, strict=True):
        assert occ.area(a) == pytest.approx(occ.area(b), rel=1e-12)


def _kinds(part, feature):
    return {lab.role: lab.kind for lab in part.faces_of(feature)}


def _radius(face):
    s = BRepAdaptor_Surface(face, True)
    kind = occ.surface_kind(face)
    return {"cylinder": lambda: s.Cylinder().Radius(), "sphere": lambda: s.Sphere().Radius()}[kind]()


def test_grooves(part):
    small = part.face("groove.small:bottom")
    assert occ.surface_kind(small) == "cylinder"
    assert _radius(small) == pytest.approx(0.6 * R, abs=1e-12) and 0.6 * R < R
    bottom = part.face("groove.tangent:bottom")
    assert occ.surface_kind(bottom) == "cylinder" and _radius(bottom) == pytest.approx(R, abs=1e-12)
    wx = [occ.centroid(part.face(f"groove.tangent:wall:{s}"))[0] for s in ("-x", "+x")]
    assert wx[1] - wx[0] == pytest.approx(2 * R, abs=1e-9)  # width exactly 2R
    # depth 1.5R below the datum
    assert BRepAdaptor_Surface(bottom).Cylinder().Location().Z() - R == pytest.approx(-1.5 * R)
    cone = BRepAdaptor_Surface(part.face("groove.evolving:bottom"), True).Cone()
    assert cone.Axis().Direction().Y() == pytest.approx(1.0)  # horizontal axis along Y
    # radius 0.4R at the start, 1.6R at the end, over 8R
    x0, y0, x1, y1 = layout(R)["groove.evolving"]
    assert cone.RefRadius() == pytest.approx(0.4 * R)
    assert math.tan(cone.SemiAngle()) * (y1 - y0) == pytest.approx(1.2 * R)


def test_butterfly_is_one_bilinear_surface_whose_normal_inverts(part):
    up, down = part.face("normal.butterfly:patch:up"), part.face("normal.butterfly:patch:down")
    for f in (up, down):
        s = BRep_Tool.Surface_s(f)
        assert isinstance(s, Geom_BSplineSurface) and s.UDegree() == 1 and s.VDegree() == 1
        assert (s.NbUPoles(), s.NbVPoles()) == (2, 2)
    su, sd = (BRep_Tool.Surface_s(f) for f in (up, down))
    for i in (1, 2):
        for j in (1, 2):
            assert su.Pole(i, j).Distance(sd.Pole(i, j)) < 1e-12  # the same surface

    def parametric_normal_z(face, surf):
        u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
        p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
        surf.D1((u0 + u1) / 2, (v0 + v1) / 2, p, du, dv)
        return du.Crossed(dv).Z(), (v0 + v1) / 2

    (nz_up, v_up), (nz_down, v_down) = parametric_normal_z(up, su), parametric_normal_z(down, sd)
    assert nz_up > 0 and v_up < 0.5
    assert nz_down < 0 and v_down > 0.5  # parametric normal points down on that triangle
    # ... yet both faces look out of the solid (up): the second is reversed
    for f in (up, down):
        u0, u1, v0, v1 = BRepTools.UVBounds_s(f)
        assert occ.outward_normal(f, (u0 + u1) / 2, (v0 + v1) / 2)[2] > 0.99
    # the wings are coplanar with the patch (the adjoined plane)
    n_wing = occ.outward_normal(part.face("normal.butterfly:wing:-x"), 0, 0)
    u0, u1, v0, v1 = BRepTools.UVBounds_s(up)
    n_up = occ.outward_normal(up, (u0 + u1) / 2, (v0 + v1) / 2)
    assert sum(a * b for a, b in zip(n_wing, n_up, strict=True)) == pytest.approx(1.0, abs=1e-12)


def test_tetrahedron_lateral_faces_collapse_at_the_apex(part):
    faces = [lab for lab in part.faces_of("normal.tetrahedron") if lab.role.startswith("lateral")]
    assert len(faces) == 3 and all(lab.kind == "bspline" for lab in faces)
    for lab in faces:
        s = BRep_Tool.Surface_s(part.face(lab.id))
        assert (s.UDegree(), s.VDegree()) == (1, 1)
        assert s.Pole(1, 2).Distance(s.Pole(2, 2)) < 1e-12  # the v = 1 row is the apex
        assert s.Pole(1, 2).Z() == pytest.approx(3 * R)
        p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
        s.D1(0.5, 1.0, p, du, dv)
        assert du.Magnitude() < 1e-12  # the normal is undefined at the apex


def test_tetrahedron_and_butterfly_pieces_have_the_exact_volume():
    by = {}
    for p in pieces(TestPartParams(R)):
        by.setdefault(p.feature, []).append(p)
    tet = by["normal.tetrahedron"][0].shape
    base = math.sqrt(3) / 4 * (6 * R) ** 2
    assert occ.volume(tet) == pytest.approx(base * 3 * R / 3, rel=1e-9)
    pad = by["normal.butterfly"][0].shape
    # top plane z = R + 0.1R * (y - y0) / 4R: mean height 1.05R over 6R x 4R
    assert occ.volume(pad) == pytest.approx(6 * R * 4 * R * 1.05 * R, rel=1e-9)


def test_blend_is_tangent_continuous_with_a_curvature_jump(part):
    cap, fillet = part.face("normal.blend:cap"), part.face("normal.blend:fillet")
    assert occ.surface_kind(cap) == "sphere" and _radius(cap) == pytest.approx(4 * R)
    torus = BRepAdaptor_Surface(fillet, True).Torus()
    rs, rt, rho = blend_radii(R)
    assert torus.MinorRadius() == pytest.approx(1.5 * R) and torus.MajorRadius() == pytest.approx(rho)
    sphere = BRepAdaptor_Surface(cap, True).Sphere()
    assert sphere.Location().Z() + 4 * R == pytest.approx(2 * R)  # top at z = 2R
    # the shared edge: normals equal (G1), curvatures differ (not G2)
    dist = BRepExtrema_DistShapeShape(cap, fillet)
    assert dist.Value() < 1e-7
    p = dist.PointOnShape1(1)

    def props(face):
        s = BRep_Tool.Surface_s(face)
        from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf

        u, v = GeomAPI_ProjectPointOnSurf(p, s).LowerDistanceParameters()
        sl = BRepLProp_SLProps(BRepAdaptor_Surface(face), u, v, 2, 1e-9)
        return occ.outward_normal(face, u, v), sorted(abs(k) for k in (sl.MinCurvature(), sl.MaxCurvature()))

    (n1, k1), (n2, k2) = props(cap), props(fillet)
    assert sum(a * b for a, b in zip(n1, n2, strict=True)) == pytest.approx(1.0, abs=1e-9)
    assert k1 == pytest.approx([1 / (4 * R)] * 2)  # sphere: 1/4R both ways
    assert k2[1] == pytest.approx(1 / (1.5 * R))  # torus across the edge: 1/1.5R, a jump
    # and the torus is tangent to the block top: its tube centre at height rt
    assert torus.Location().Z() == pytest.approx(rt) and rt == pytest.approx(1.5 * R)


def test_smooth_surface(part):
    kinds = _kinds(part, "smooth")
    assert kinds["convex"] == "cylinder" and kinds["concave"] == "cone" and kinds["ruled"] == "bspline"
    cyl = BRepAdaptor_Surface(part.face("smooth:convex"), True).Cylinder()
    assert cyl.Radius() == pytest.approx(12 * R) and abs(cyl.Axis().Direction().X()) == pytest.approx(1.0)
    cone = BRepAdaptor_Surface(part.face("smooth:concave"), True).Cone()
    assert math.sin(cone.SemiAngle()) == pytest.approx(4 * R / (12 * R))  # 6R -> 10R over 12R
    zmax = max(occ.centroid(part.face(f"smooth:{r}"))[2] for r in ("convex", "ruled", "concave"))
    assert zmax <= 3 * R


def test_undercut_overhangs_by_ten_degrees(part):
    f = part.face("undercut:overhang")
    n = occ.outward_normal(f, 0, 0)
    assert math.degrees(math.asin(-n[2])) == pytest.approx(10.0)  # normal points down: overhang
    assert n[0] > 0


def test_cuboids_and_sharp_features(part):
    for where in ("cuboids.top", "cuboids.side"):
        tops = [lab for lab in part.faces_of(where) if lab.role.startswith("cube") and lab.role.endswith(":top")]
        assert len(tops) == 4
    edges = sorted(math.sqrt(occ.area(part.face(f"cuboids.top:cube{i}:top"))) for i in range(1, 5))
    assert edges == pytest.approx([0.5, 1.0, 2.5, 5.0])
    side_cube = part.face("cuboids.side:cube4:side:-x")  # on the wall's vertical face
    assert abs(occ.outward_normal(side_cube, 0, 0)[0] + 1) < 1e-12
    assert _kinds(part, "sharp.cylinder") == {
        "side:-x": "cylinder",
        "side:+x": "cylinder",
        "top:-x": "plane",
        "top:+x": "plane",
    }
    assert _radius(part.face("sharp.cylinder:side:-x")) == pytest.approx(4 * R)


def test_type2_defects_in_the_solid(part):
    x0, y0, x1, y1 = layout(R)["discontinuity.pad"]
    for k, w in enumerate(GAP_WIDTHS, start=1):
        a = occ.centroid(part.face(f"discontinuity.gap:gap{k}:wall:-x"))[0]
        b = occ.centroid(part.face(f"discontinuity.gap:gap{k}:wall:+x"))[0]
        assert b - a == pytest.approx(w, abs=1e-9)
    upper = occ.centroid(part.face("discontinuity.overlap:upper"))
    assert upper[2] == pytest.approx(2 * R + OVERLAP_RISE, abs=1e-12)
    assert occ.area(part.face("discontinuity.hole:pocket1:bottom")) == pytest.approx(4 * R * R)
    assert occ.area(part.face("discontinuity.hole:pocket2:bottom")) == pytest.approx(0.16 * R * R)


def test_features_keep_two_r_of_clear_block_top():
    rects = layout(R)
    ids = list(rects)
    for i, a in enumerate(ids):
        ax0, ay0, ax1, ay1 = rects[a]
        assert 0 <= ax0 and ax1 <= 200 and 0 <= ay0 and ay1 <= 200
        for b in ids[i + 1 :]:
            bx0, by0, bx1, by1 = rects[b]
            gap = max(bx0 - ax1, ax0 - bx1, by0 - ay1, ay0 - by1)
            assert gap >= 2 * R - 1e-9, (a, b, gap)


def test_features_stay_inside_their_footprint(part):
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib

    rects = layout(R)
    owner = {f.id: f.id for f in FEATURES}
    for sub in ("crossing", "hole", "gap", "overlap"):
        owner[f"discontinuity.{sub}"] = "discontinuity.pad"
    for f, lab in zip(part.faces, part.labels, strict=True):
        if lab.feature == "block":
            continue
        box = Bnd_Box()
        BRepBndLib.AddOptimal_s(f, box, False, False)
        xmin, ymin, zmin, xmax, ymax, zmax = box.Get()
        x0, y0, x1, y1 = rects[owner[lab.feature]]
        assert x0 - 1e-6 <= xmin and xmax <= x1 + 1e-6 and y0 - 1e-6 <= ymin and ymax <= y1 + 1e-6, lab.id
        assert zmax <= 3 * R + 1e-6 and zmin >= -2 * R - 1e-6, lab.id


@pytest.mark.parametrize(
    "bad, words",
    [
        (0.0, "> 0"),
        (-5.0, "> 0"),
        (float("nan"), "finite"),
        (float("inf"), "finite"),
        (0.5, "below"),
        (6.0, "block"),
        ("5", "number"),
    ],
)
def test_wrong_parameters_give_a_clear_error(bad, words):
    with pytest.raises(CadError, match=words):
        TestPartParams(bad)


def test_other_tool_radius_builds_a_valid_part():
    p = build_testpart(TestPartParams(3.0))
    assert occ.is_valid(p.shape) and {lab.feature for lab in p.labels} == {f.id for f in FEATURES}


def test_surface_model_has_true_cad_defects():
    sm = build_surface_model(TestPartParams(R))
    assert not sm.is_solid
    ids = {lab.id for lab in sm.labels}
    assert len(ids) == len(sm.labels)
    # gaps: real distances between neighbouring faces, as wide as specified
    strips = [
        sm.face("discontinuity.hole:top"),
        sm.face("discontinuity.gap:strip:1"),
        sm.face("discontinuity.gap:strip:2"),
        sm.face("discontinuity.overlap:lower"),
    ]
    for (a, b), w in zip(pairwise(strips), GAP_WIDTHS, strict=True):
        assert BRepExtrema_DistShapeShape(a, b).Value() == pytest.approx(w, abs=1e-9)
    # overlap: the upper face is 0.02 above the lower one over a 1R strip
    lo, hi = sm.face("discontinuity.overlap:lower"), sm.face("discontinuity.overlap:upper")
    assert BRepExtrema_DistShapeShape(lo, hi).Value() == pytest.approx(OVERLAP_RISE, abs=1e-9)
    xs_lo = [occ.centroid(lo)[0] + s * occ.area(lo) / (16 * R) for s in (-1, 1)]
    xs_hi = [occ.centroid(hi)[0] + s * occ.area(hi) / (16 * R) for s in (-1, 1)]
    assert xs_lo[1] - xs_hi[0] == pytest.approx(R)
    # hole: the pad top misses the two patches and no pocket faces exist
    plate = sm.face("discontinuity.hole:top")
    assert occ.area(plate) == pytest.approx((4.75 * R - 0.25) * 8 * R - (4 * R * R + 0.16 * R * R), rel=1e-9)
    assert not any(lab.feature == "discontinuity.hole" and "pocket" in lab.role for lab in sm.labels)
    # crossing: the two planes intersect, each extended past the ridge
    a, b = sm.face("discontinuity.crossing:plane:-x"), sm.face("discontinuity.crossing:plane:+x")
    assert BRepExtrema_DistShapeShape(a, b).Value() < 1e-9
    x0 = layout(R)["discontinuity.pad"][0]
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib

    box = Bnd_Box()
    BRepBndLib.AddOptimal_s(a, box, False, False)
    assert box.Get()[3] == pytest.approx(x0 + 3 * R)  # reaches 1R past the ridge at 2R
