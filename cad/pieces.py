"""The features as pieces: solids whose faces have roles (top, side:+x, bottom, …), built in
place on the block from the layout. cad/testpart.py merges them by labelled booleans."""

from __future__ import annotations

import math
from dataclasses import dataclass

from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve
from OCP.BRepAlgoAPI import BRepAlgoAPI_Common, BRepAlgoAPI_Cut
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakeWire
from OCP.BRepPrimAPI import BRepPrimAPI_MakeCone, BRepPrimAPI_MakeCylinder, BRepPrimAPI_MakeRevol
from OCP.BRepTools import BRepTools
from OCP.GC import GC_MakeArcOfCircle, GC_MakeSegment
from OCP.Geom import Geom_BSplineSurface, Geom_TrimmedCurve
from OCP.GeomAbs import GeomAbs_CurveType
from OCP.GeomFill import GeomFill
from OCP.gp import gp_Ax1, gp_Ax2, gp_Dir, gp_Pnt
from OCP.TColgp import TColgp_Array2OfPnt
from OCP.TColStd import TColStd_Array1OfInteger, TColStd_Array1OfReal
from OCP.TopAbs import TopAbs_EDGE
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS, TopoDS_Face, TopoDS_Shape

from cad import occ
from cad.errors import CadError
from cad.layout import BLOCK, CROSSING_ANGLE, CUBE_EDGES, GAP_WIDTHS, OVERLAP_RISE, TestPartParams, blend_radii, layout

# ---------------------------------------------------------------------------- pieces


@dataclass
class Piece:
    """A solid whose faces have roles; `op` says whether it is fused on or cut away."""

    feature: str
    shape: TopoDS_Shape
    roles: list[str]
    op: str  # "add" | "cut"


def _direction_tag(face: TopoDS_Face) -> str:
    """top/bottom/+x/-x/+y/-y for axis-aligned planar faces, else 'slope' or the kind."""
    kind = occ.surface_kind(face)
    if kind != "plane":
        return kind
    u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
    n = occ.outward_normal(face, (u0 + u1) / 2, (v0 + v1) / 2)
    tags = {
        (0, 0, 1): "top",
        (0, 0, -1): "bottom",
        (1, 0, 0): "+x",
        (-1, 0, 0): "-x",
        (0, 1, 0): "+y",
        (0, -1, 0): "-y",
    }
    for d, tag in tags.items():
        if sum(a * b for a, b in zip(n, d, strict=True)) > 1 - 1e-9:
            return tag
    return "slope"


def _piece(feature: str, shape: TopoDS_Shape, op: str, names: dict[str, str], prefix: str = "") -> Piece:
    """Roles from each face's direction tag through `names` (tag -> role); unnamed tags are
    used as they are. `prefix` distinguishes several pieces of one feature."""
    roles = []
    for f in occ.faces(shape):
        tag = _direction_tag(f)
        role = names.get(tag, tag)
        roles.append(f"{prefix}{role}")
    return Piece(feature, shape, roles, op)


BOX_ROLES = {"top": "top", "bottom": "bottom", "+x": "side:+x", "-x": "side:-x", "+y": "side:+y", "-y": "side:-y"}


def _cylinder(origin, axis, xdir, radius: float, height: float, angle: float = 2 * math.pi) -> TopoDS_Shape:
    ax = gp_Ax2(occ.pnt(origin), gp_Dir(*axis), gp_Dir(*xdir))
    return BRepPrimAPI_MakeCylinder(ax, radius, height, angle).Shape()


def _bilinear_face(
    p00, p10, p01, p11, v_range: tuple[float, float] = (0.0, 1.0)
) -> tuple[TopoDS_Face, Geom_BSplineSurface]:
    """A face on the degree-1x1 B-spline with poles p(u, v), restricted to v_range."""
    poles = TColgp_Array2OfPnt(1, 2, 1, 2)
    poles.SetValue(1, 1, occ.pnt(p00))
    poles.SetValue(2, 1, occ.pnt(p10))
    poles.SetValue(1, 2, occ.pnt(p01))
    poles.SetValue(2, 2, occ.pnt(p11))
    knots = TColStd_Array1OfReal(1, 2)
    knots.SetValue(1, 0.0)
    knots.SetValue(2, 1.0)
    mults = TColStd_Array1OfInteger(1, 2)
    mults.SetValue(1, 2)
    mults.SetValue(2, 2)
    surf = Geom_BSplineSurface(poles, knots, knots, mults, mults, 1, 1)
    mk = BRepBuilderAPI_MakeFace(surf, 0.0, 1.0, v_range[0], v_range[1], 1e-7)
    if not mk.IsDone():
        raise CadError(f"bilinear face failed (error {mk.Error()})")
    return mk.Face(), surf


def _block(r: float) -> list[Piece]:
    bx, by, bz = BLOCK
    return [_piece("block", occ.box(0, 0, -bz, bx, by, 0), "add", BOX_ROLES)]


def _cuboids_top(r, x0, y0, x1, y1) -> list[Piece]:
    out = []
    cx = (x0 + x1) / 2
    for i, e in enumerate(CUBE_EDGES):
        s, cy = e * r, y0 + (1 + 2 * i) * r
        shape = occ.box(cx - s / 2, cy - s / 2, 0, cx + s / 2, cy + s / 2, s)
        out.append(_piece("cuboids.top", shape, "add", BOX_ROLES, prefix=f"cube{i + 1}:"))
    return out


def _groove_small(r, x0, y0, x1, y1) -> list[Piece]:
    rad = 0.6 * r
    # seam up (+Z), outside the block, so the groove surface is one seamless half-cylinder
    shape = _cylinder((x0 + rad, y0, 0), (0, 1, 0), (0, 0, 1), rad, y1 - y0)
    return [_piece("groove.small", shape, "cut", {"cylinder": "bottom", "-y": "end:-y", "+y": "end:+y"})]


def _groove_tangent(r, x0, y0, x1, y1) -> list[Piece]:
    zc = -0.5 * r  # axis of the bottom; walls from the datum down to it, depth 1.5R

    def p(x, z):
        return gp_Pnt(x, y0, z)

    # one profile (walls, half-circle bottom) swept along Y: plane walls, one cylinder, one
    # planar face at each end
    curves = [
        GC_MakeSegment(p(x0, 1.0), p(x0, zc)).Value(),
        GC_MakeArcOfCircle(p(x0, zc), p(x0 + r, zc - r), p(x1, zc)).Value(),
        GC_MakeSegment(p(x1, zc), p(x1, 1.0)).Value(),
        GC_MakeSegment(p(x1, 1.0), p(x0, 1.0)).Value(),
    ]
    tool = occ.prism(_curve_face(curves), (0, y1 - y0, 0))
    names = {"+x": "wall:+x", "-x": "wall:-x", "-y": "end:-y", "+y": "end:+y", "cylinder": "bottom"}
    return [_piece("groove.tangent", tool, "cut", names)]


def _curve_face(curves) -> TopoDS_Face:
    wire = BRepBuilderAPI_MakeWire()
    for c in curves:
        wire.Add(BRepBuilderAPI_MakeEdge(c).Edge())
    if not wire.IsDone():
        raise CadError("profile wire failed")
    mk = BRepBuilderAPI_MakeFace(wire.Wire(), True)
    if not mk.IsDone():
        raise CadError("profile face failed")
    return mk.Face()


def _groove_evolving(r, x0, y0, x1, y1) -> list[Piece]:
    ax = gp_Ax2(gp_Pnt((x0 + x1) / 2, y0, 0), gp_Dir(0, 1, 0), gp_Dir(0, 0, 1))
    shape = BRepPrimAPI_MakeCone(ax, 0.4 * r, 1.6 * r, y1 - y0).Shape()
    return [_piece("groove.evolving", shape, "cut", {"cone": "bottom", "-y": "end:-y", "+y": "end:+y"})]


def _cuboids_side(r, x0, y0, x1, y1) -> list[Piece]:
    wx = x0 + r  # the wall's -X face, which carries the cuboids
    out = [
        _piece(
            "cuboids.side",
            occ.box(wx, y0, 0, x1, y1, 3 * r),
            "add",
            {
                "top": "wall:top",
                "-x": "wall:-x",
                "+x": "wall:+x",
                "-y": "wall:-y",
                "+y": "wall:+y",
                "bottom": "wall:bottom",
            },
        )
    ]
    for i, e in enumerate(CUBE_EDGES):
        s, cy, cz = e * r, y0 + (1 + 2 * i) * r, 1.5 * r
        shape = occ.box(wx - s, cy - s / 2, cz - s / 2, wx, cy + s / 2, cz + s / 2)
        out.append(_piece("cuboids.side", shape, "add", BOX_ROLES, prefix=f"cube{i + 1}:"))
    return out


def _face_with_normal(shape: TopoDS_Shape, tag: str) -> TopoDS_Face:
    found = [f for f in occ.faces(shape) if _direction_tag(f) == tag]
    if len(found) != 1:
        raise CadError(f"expected one {tag} face, found {len(found)}")
    return found[0]


def _top_edge(face: TopoDS_Face):
    """The edge of a vertical end face that is not a straight line (its top curve)."""

    exp, found = TopExp_Explorer(face, TopAbs_EDGE), []
    while exp.More():
        e = TopoDS.Edge_s(exp.Current())
        if BRepAdaptor_Curve(e).GetType() != GeomAbs_CurveType.GeomAbs_Line:
            found.append(e)
        exp.Next()
    if len(found) != 1:
        raise CadError(f"smooth: expected one curved top edge, found {len(found)}")
    return found[0]


def _oriented_curve(edge, y_start: float):
    """The edge's 3D curve, trimmed, running from y = y_start."""

    adaptor = BRepAdaptor_Curve(edge)
    curve = BRep_Tool.Curve_s(edge, 0.0, 1.0)
    trimmed = Geom_TrimmedCurve(curve, adaptor.FirstParameter(), adaptor.LastParameter())
    if abs(trimmed.StartPoint().Y() - y_start) > abs(trimmed.EndPoint().Y() - y_start):
        trimmed.Reverse()
    return trimmed


def _smooth(r, x0, y0, x1, y1) -> list[Piece]:
    """Convex cylinder (x0..x0+12R), ruled (..+24R), concave cone (..+36R); top at most 3R."""
    yc, top = (y0 + y1) / 2, 3 * r
    xa, xb = x0 + 12 * r, x0 + 24 * r
    # convex: cylinder of radius 12R, axis along X, its top line at z = 3R; seam at the bottom
    cyl = _cylinder((x0 - 1, yc, top - 12 * r), (1, 0, 0), (0, 0, -1), 12 * r, 12 * r + 2)
    common = BRepAlgoAPI_Common(occ.box(x0, y0, 0, xa, y1, top + 1), cyl)
    if not common.IsDone():
        raise CadError("smooth: convex common failed")
    convex = common.Shape()
    # concave: cone whose lowest generatrix is horizontal at z = R; radius 6R at xb, 10R at x1
    sin_a = (10 * r - 6 * r) / (x1 - xb)
    alpha = math.asin(sin_a)
    d = (math.cos(alpha), 0.0, math.sin(alpha))
    apex = (xb - 6 * r / sin_a, yc, r)
    s0, s1 = 4 * r / sin_a, 12 * r / sin_a  # along the generatrix: radius 4R .. 12R, past both ends
    t0, t1 = s0 * math.cos(alpha), s1 * math.cos(alpha)
    base = tuple(a + t0 * di for a, di in zip(apex, d, strict=True))
    ax = gp_Ax2(occ.pnt(base), gp_Dir(*d), gp_Dir(-math.sin(alpha), 0, math.cos(alpha)))
    cone = BRepPrimAPI_MakeCone(ax, t0 * math.tan(alpha), t1 * math.tan(alpha), t1 - t0).Shape()
    cut = BRepAlgoAPI_Cut(occ.box(xb, y0, 0, x1, y1, top + 1), cone)
    if not cut.IsDone():
        raise CadError("smooth: concave cut failed")
    concave = cut.Shape()
    # ruled: a ruled top between the convex end arc and the concave start curve, planar
    # sides, the two end faces themselves, planar bottom
    end_a, end_b = _face_with_normal(convex, "+x"), _face_with_normal(concave, "-x")
    top_a, top_b = _top_edge(end_a), _top_edge(end_b)
    ca, cb = _oriented_curve(top_a, y0), _oriented_curve(top_b, y0)
    mk = BRepBuilderAPI_MakeFace(GeomFill.Surface_s(ca, cb), 1e-7)
    if not mk.IsDone():
        raise CadError("smooth: ruled face failed")
    za0, za1 = ca.StartPoint().Z(), ca.EndPoint().Z()
    zb0, zb1 = cb.StartPoint().Z(), cb.EndPoint().Z()
    ruled = occ.sew_solid(
        [
            mk.Face(),
            end_a,
            end_b,
            occ.polygon_face([(xa, y0, 0), (xb, y0, 0), (xb, y0, zb0), (xa, y0, za0)]),
            occ.polygon_face([(xa, y1, 0), (xa, y1, za1), (xb, y1, zb1), (xb, y1, 0)]),
            occ.polygon_face([(xa, y0, 0), (xa, y1, 0), (xb, y1, 0), (xb, y0, 0)]),
        ]
    )
    names = {"+y": "side:+y", "-y": "side:-y", "-x": "end:-x", "+x": "end:+x", "bottom": "bottom"}
    out = [
        _piece("smooth", convex, "add", {**names, "cylinder": "convex"}),
        _piece("smooth", concave, "add", {**names, "cone": "concave"}),
        _piece("smooth", ruled, "add", {**names, "bspline": "ruled"}),
    ]
    return out


def _blend(r, x0, y0, x1, y1) -> list[Piece]:
    rs, rt, rho = blend_radii(r)
    ztop = 2 * r
    zc = ztop - rs
    k = rs / (rs + rt)  # tangent point between sphere and torus, on the line of centres
    tx, tz = rho * k, zc + (rt - zc) * k
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2

    # profile in the XZ plane through the axis: axis, sphere arc, concave torus arc, base
    def p(x, z):
        return gp_Pnt(cx + x, cy, z)

    a_sph = math.atan2(tz - zc, tx)
    mid_s = p(rs * math.cos((a_sph + math.pi / 2) / 2), zc + rs * math.sin((a_sph + math.pi / 2) / 2))
    ang_t = math.atan2(tz - rt, tx - rho)  # on the tube circle, centre (rho, rt)
    ang_m = (ang_t + (-math.pi / 2)) / 2
    mid_t = p(rho + rt * math.cos(ang_m), rt + rt * math.sin(ang_m))
    edges = [
        GC_MakeArcOfCircle(p(0, ztop), mid_s, p(tx, tz)).Value(),
        GC_MakeArcOfCircle(p(tx, tz), mid_t, p(rho, 0)).Value(),
        GC_MakeSegment(p(rho, 0), p(0, 0)).Value(),
        GC_MakeSegment(p(0, 0), p(0, ztop)).Value(),
    ]
    face = _curve_face(edges)
    rev = BRepPrimAPI_MakeRevol(face, gp_Ax1(gp_Pnt(cx, cy, 0), gp_Dir(0, 0, 1)), 2 * math.pi)
    if not rev.IsDone():
        raise CadError("normal.blend: revolution failed")
    return [_piece("normal.blend", rev.Shape(), "add", {"sphere": "cap", "torus": "fillet"})]


def _butterfly_faces(r, x0, y0, x1, y1):
    """The butterfly top: (patch up, patch down, wing -x, wing +x) and its corner points."""
    z, h = r, 0.1 * r
    P0, P1 = (x0, y0, z), (x1, y0, z)
    Q0, Q1 = (x1, y1, z + h), (x0, y1, z + h)
    centre = ((x0 + x1) / 2, (y0 + y1) / 2, z + h / 2)
    up, surf = _bilinear_face(P0, P1, Q0, Q1, (0.0, 0.5))
    down, _ = _bilinear_face(P0, P1, Q0, Q1, (0.5, 1.0))
    down.Reverse()  # its parametric normal points down; the solid needs it outward (up)
    wing_l = occ.polygon_face([P0, centre, Q1])
    wing_r = occ.polygon_face([P1, Q0, centre])
    return (up, down, wing_l, wing_r), (P0, P1, Q0, Q1)


def _butterfly(r, x0, y0, x1, y1) -> list[Piece]:
    (up, down, wing_l, wing_r), (P0, P1, Q0, Q1) = _butterfly_faces(r, x0, y0, x1, y1)
    b = [(x0, y0, 0), (x1, y0, 0), (x1, y1, 0), (x0, y1, 0)]
    sides = [
        occ.polygon_face([b[0], b[1], P1, P0]),
        occ.polygon_face([b[1], b[2], Q0, P1]),
        occ.polygon_face([b[2], b[3], Q1, Q0]),
        occ.polygon_face([b[3], b[0], P0, Q1]),
        occ.polygon_face(b),
    ]
    solid = occ.sew_solid([up, down, wing_l, wing_r, *sides])
    roles = []
    for f in occ.faces(solid):
        kind = occ.surface_kind(f)
        if kind == "bspline":
            u0, u1, v0, v1 = BRepTools.UVBounds_s(f)
            roles.append("patch:up" if (v0 + v1) / 2 < 0.5 else "patch:down")
            continue
        tag = _direction_tag(f)
        if tag == "slope":
            c = occ.centroid(f)
            roles.append("wing:-x" if c[0] < (x0 + x1) / 2 else "wing:+x")
        else:
            roles.append(BOX_ROLES[tag])
    return [Piece("normal.butterfly", solid, roles, "add")]


def pad_geometry(r, x0, y0):
    """Pad-local positions of the type-2 defects (mm, absolute)."""
    return {
        "top": 2 * r,
        "ridge_x": x0 + 2 * r,
        "crossing_x1": x0 + 4 * r,
        "ridge_h": 2 * r * math.tan(math.radians(CROSSING_ANGLE)),
        "pockets": [(x0 + 6 * r, y0 + 2.5 * r, 2 * r), (x0 + 6 * r, y0 + 6 * r, 0.4 * r)],
        "gaps": [(x0 + (8.75 + 0.75 * i) * r, w) for i, w in enumerate(GAP_WIDTHS)],
        "overlap": (x0 + 12 * r, x0 + 13 * r),  # the upper face starts, the lower face ends
        "depth": 0.5 * r,
    }


def _discontinuities(r, x0, y0, x1, y1) -> list[Piece]:
    g = pad_geometry(r, x0, y0)
    top = g["top"]
    out = [_piece("discontinuity.pad", occ.box(x0, y0, 0, x1, y1, top), "add", BOX_ROLES)]
    roof = occ.prism(
        occ.polygon_face([(x0, y0, top), (g["ridge_x"], y0, top + g["ridge_h"]), (g["crossing_x1"], y0, top)]),
        (0, y1 - y0, 0),
    )
    roles = []
    for f in occ.faces(roof):
        tag = _direction_tag(f)
        if tag == "slope":
            roles.append("plane:-x" if occ.centroid(f)[0] < g["ridge_x"] else "plane:+x")
        else:
            roles.append({"-y": "end:-y", "+y": "end:+y"}.get(tag, tag))
    out.append(Piece("discontinuity.crossing", roof, roles, "add"))
    walls = {"+x": "wall:+x", "-x": "wall:-x", "+y": "wall:+y", "-y": "wall:-y"}
    for i, (cx, cy, s) in enumerate(g["pockets"]):
        pocket = occ.box(cx - s / 2, cy - s / 2, top - g["depth"], cx + s / 2, cy + s / 2, top + 1)
        out.append(_piece("discontinuity.hole", pocket, "cut", walls, prefix=f"pocket{i + 1}:"))
    for i, (cx, w) in enumerate(g["gaps"]):
        slot = occ.box(cx - w / 2, y0 - 1, top - g["depth"], cx + w / 2, y1 + 1, top + 1)
        out.append(_piece("discontinuity.gap", slot, "cut", walls, prefix=f"gap{i + 1}:"))
    xo = g["overlap"][0]
    step = occ.box(xo, y0, top, x1, y1, top + OVERLAP_RISE)
    out.append(_piece("discontinuity.overlap", step, "add", {**BOX_ROLES, "top": "upper", "-x": "step"}))
    return out


def _tetrahedron(r, x0, y0, x1, y1) -> list[Piece]:
    a, b = (x0, y0, 0.0), (x1, y0, 0.0)
    c = ((x0 + x1) / 2, y1, 0.0)
    t = ((x0 + x1) / 2, y0 + math.sqrt(3) * r, 3 * r)  # apex over the base centroid
    lateral = []
    for p, q in ((a, b), (b, c), (c, a)):
        face, _ = _bilinear_face(p, q, t, t)
        lateral.append(face)
    solid = occ.sew_solid([*lateral, occ.polygon_face([a, c, b])])
    roles = []
    for f in occ.faces(solid):
        if occ.surface_kind(f) != "bspline":
            roles.append("bottom")
            continue
        nx, ny, _ = occ.outward_normal(f, 0.5, 0.25)
        roles.append("lateral:-y" if ny < -0.5 else ("lateral:+x" if nx > 0 else "lateral:-x"))
    return [Piece("normal.tetrahedron", solid, roles, "add")]


def _sharp_cylinder(r, x0, y0, x1, y1) -> list[Piece]:
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    # two half-cylinders so that the -X side (milled upwards) and +X side (downwards) are
    # separate faces
    west = _cylinder((cx, cy, 0), (0, 0, 1), (0, 1, 0), 4 * r, 3 * r, math.pi)
    east = _cylinder((cx, cy, 0), (0, 0, 1), (0, -1, 0), 4 * r, 3 * r, math.pi)
    return [
        _piece("sharp.cylinder", west, "add", {"cylinder": "side:-x", "top": "top:-x"}),
        _piece("sharp.cylinder", east, "add", {"cylinder": "side:+x", "top": "top:+x"}),
    ]


def _sharp_block(r, x0, y0, x1, y1) -> list[Piece]:
    return [_piece("sharp.block", occ.box(x0, y0, 0, x1, y1, 3 * r), "add", BOX_ROLES)]


def _undercut(r, x0, y0, x1, y1) -> list[Piece]:
    h = 3 * r
    prof = occ.polygon_face([(x0, y0, 0), (x0 + 6 * r, y0, 0), (x1, y0, h), (x0, y0, h)])
    solid = occ.prism(prof, (0, y1 - y0, 0))
    return [_piece("undercut", solid, "add", {**BOX_ROLES, "slope": "overhang"})]


BUILDERS = {
    "cuboids.top": _cuboids_top,
    "groove.small": _groove_small,
    "groove.tangent": _groove_tangent,
    "groove.evolving": _groove_evolving,
    "cuboids.side": _cuboids_side,
    "smooth": _smooth,
    "normal.blend": _blend,
    "normal.butterfly": _butterfly,
    "discontinuity.pad": _discontinuities,
    "normal.tetrahedron": _tetrahedron,
    "sharp.cylinder": _sharp_cylinder,
    "sharp.block": _sharp_block,
    "undercut": _undercut,
}


def pieces(params: TestPartParams) -> list[Piece]:
    r = params.tool_radius
    out = _block(r)
    for fid, rect in layout(r).items():
        out.extend(BUILDERS[fid](r, *rect))
    return out
