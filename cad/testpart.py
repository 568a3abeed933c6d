"""The test part of Thiebaut, Lartigue & Duc (1999) as an exact, labelled B-rep.

`build_testpart(params)` returns one valid solid whose every face carries a label
`<feature id>:<role>[:<k>]` (see `shared/spec/testpart.md`). Features are built in place as
*pieces* (solids whose faces have roles), then merged onto the block by one labelled fuse and
one labelled cut whose OCC history carries the roles to the result faces.
`build_surface_model(params)` returns the surface-model variant, where the type-2 defects are
true CAD defects (gaps, overlap, missing face, crossing faces).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

from OCP.BRep import BRep_Builder
from OCP.BRepAlgoAPI import BRepAlgoAPI_Common, BRepAlgoAPI_Cut, BRepAlgoAPI_Fuse
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakeWire
from OCP.BRepPrimAPI import BRepPrimAPI_MakeCone, BRepPrimAPI_MakeCylinder, BRepPrimAPI_MakeRevol
from OCP.BRepTools import BRepTools
from OCP.GC import GC_MakeArcOfCircle, GC_MakeSegment
from OCP.Geom import Geom_BSplineSurface
from OCP.GeomFill import GeomFill
from OCP.gp import gp_Ax1, gp_Ax2, gp_Dir, gp_Pnt
from OCP.TColgp import TColgp_Array2OfPnt
from OCP.TColStd import TColStd_Array1OfInteger, TColStd_Array1OfReal
from OCP.TopAbs import TopAbs_FACE
from OCP.TopExp import TopExp
from OCP.TopoDS import TopoDS, TopoDS_Face, TopoDS_Shape, TopoDS_Shell
from OCP.TopTools import TopTools_IndexedMapOfShape, TopTools_ListOfShape

from cad import occ
from cad.occ import CadError

BLOCK = (200.0, 200.0, 40.0)  # x, y, depth below the datum z = 0 (spec: frame and block)
FOOTPRINT = (0.0, 0.0, BLOCK[0], BLOCK[1])  # the part's XY extent, mm: every feature stands on the block
MIN_TOOL_RADIUS = 1.0  # below this the 0.5 mm gap no longer fits between its neighbours


@dataclass(frozen=True)
class Feature:
    id: str
    defect_type: int | None  # the paper's 1-7; None for the block
    description: str


FEATURES: tuple[Feature, ...] = (
    Feature(
        "block",
        None,
        "base block 200 x 200 x 40; its sides x = 0 and x = 200 are where the paper saw unexplained deviations",
    ),
    Feature("cuboids.top", 6, "four small cuboids (0.1R, 0.2R, 0.5R, 1R) on the horizontal block top"),
    Feature("groove.small", 1, "semicircular groove of radius 0.6R < R, next to the small cuboids"),
    Feature(
        "groove.tangent",
        1,
        "slot of width exactly 2R with a half-cylinder bottom of radius R: the tool touches both walls",
    ),
    Feature(
        "groove.evolving",
        1,
        "half-cone groove whose radius grows from 0.4R to 1.6R along Y: smallest machinable concave radius",
    ),
    Feature("cuboids.side", 6, "the same four cuboids on the vertical -X face of a wall 2R x 8R x 3R"),
    Feature("smooth", 5, "convex cylinder (radius 12R, axis along X), ruled surface, concave cone (radius 6R to 10R)"),
    Feature(
        "normal.blend",
        3,
        "dome: sphere cap (radius 4R) blended into the block top by a concave torus (tube 1.5R); curvature jumps",
    ),
    Feature(
        "normal.butterfly",
        3,
        "bilinear B-spline patch between two oppositely oriented segments: its normal inverts; coplanar adjoined plane",
    ),
    Feature("discontinuity.pad", 2, "the pad 14R x 8R x 2R that carries the type-2 defects"),
    Feature("discontinuity.crossing", 2, "two planes crossing at a ridge (+-15 deg)"),
    Feature("discontinuity.hole", 2, "missing patches: square pockets 2R x 2R and 0.4R x 0.4R, depth 0.5R"),
    Feature("discontinuity.gap", 2, "narrow gaps 0.5, 0.1 and 0.02 mm wide between coplanar faces, depth 0.5R"),
    Feature("discontinuity.overlap", 2, "two coplanar faces overlapping over a 1R strip, the second 0.02 mm higher"),
    Feature(
        "normal.tetrahedron",
        3,
        "tetrahedron (base side 6R, height 3R) whose lateral faces are bilinear patches collapsed at the apex",
    ),
    Feature(
        "sharp.cylinder",
        7,
        "right cylinder (diameter 8R, height 3R) with a sharp top edge; -X side milled upwards, +X downwards",
    ),
    Feature("sharp.block", 7, "parallelepiped 8R x 6R x 3R with sharp edges and vertices"),
    Feature(
        "undercut",
        4,
        "block 6R x 6R x 3R whose +X face overhangs by 10 deg: the region under it is out of reach in 3 axes",
    ),
)
FEATURE_BY_ID = {f.id: f for f in FEATURES}

GAP_WIDTHS = (0.5, 0.1, 0.02)  # mm, not scaled by R (spec)
OVERLAP_RISE = 0.02  # mm
CUBE_EDGES = (0.1, 0.2, 0.5, 1.0)  # x R
CROSSING_ANGLE = 15.0  # deg
UNDERCUT_ANGLE = 10.0  # deg


@dataclass(frozen=True)
class TestPartParams:
    """Parameters of the test part. All lengths in mm.

    tool_radius : R, the ball-end tool radius every feature size is a multiple of (spec: 5).
    """

    __test__ = False  # not a pytest class, whatever its name

    tool_radius: float = 5.0

    def __post_init__(self) -> None:
        r = self.tool_radius
        if not isinstance(r, (int, float)) or isinstance(r, bool) or not math.isfinite(r):
            raise CadError(f"tool_radius must be a finite number of mm, got {r!r}")
        if r <= 0:
            raise CadError(f"tool_radius must be > 0 mm, got {r}")
        if r < MIN_TOOL_RADIUS:
            raise CadError(
                f"tool_radius {r} mm is below {MIN_TOOL_RADIUS} mm: the 0.5 mm gap of "
                "discontinuity.gap no longer fits between its neighbours"
            )
        layout(r)  # raises when the features no longer fit the block


@dataclass(frozen=True)
class FaceLabel:
    id: str  # "<feature>:<role>[:<k>]"
    feature: str
    role: str
    kind: str  # plane, cylinder, cone, sphere, torus, bspline, ...
    defect_type: int | None


@dataclass
class TestPart:
    """A labelled B-rep: `faces[i]` carries `labels[i]`."""

    __test__ = False

    params: TestPartParams
    shape: TopoDS_Shape
    faces: list[TopoDS_Face]
    labels: list[FaceLabel]
    features: tuple[Feature, ...] = FEATURES
    is_solid: bool = True
    _index: dict[str, int] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._index = {lab.id: i for i, lab in enumerate(self.labels)}

    def face(self, face_id: str) -> TopoDS_Face:
        return self.faces[self._index[face_id]]

    def label(self, face_id: str) -> FaceLabel:
        return self.labels[self._index[face_id]]

    def faces_of(self, feature_id: str) -> list[FaceLabel]:
        return [lab for lab in self.labels if lab.feature == feature_id]


# ---------------------------------------------------------------------------- layout

# footprints (x, y) in units of R, for the rows of the spec from the front (y small) back
ROWS: tuple[tuple[str, ...], ...] = (
    ("normal.tetrahedron", "sharp.cylinder", "sharp.block", "undercut"),
    ("normal.blend", "normal.butterfly", "discontinuity.pad"),
    ("smooth",),
    ("cuboids.top", "groove.small", "groove.tangent", "groove.evolving", "cuboids.side"),
)


def _blend_radii(r: float) -> tuple[float, float, float]:
    """(sphere radius, torus tube radius, torus major radius) of normal.blend."""
    rs, rt, ztop = 4 * r, 1.5 * r, 2 * r
    zc = ztop - rs  # sphere centre height
    rho = math.sqrt((rs + rt) ** 2 - (rt - zc) ** 2)
    return rs, rt, rho


def _footprint(fid: str, r: float) -> tuple[float, float]:
    if fid == "normal.blend":
        d = 2 * _blend_radii(r)[2]
        return d, d
    if fid == "undercut":
        return 6 * r + 3 * r * math.tan(math.radians(UNDERCUT_ANGLE)), 6 * r
    if fid == "normal.tetrahedron":
        return 6 * r, 3 * math.sqrt(3) * r
    sizes = {
        "sharp.cylinder": (8, 8),
        "sharp.block": (8, 6),
        "normal.butterfly": (6, 4),
        "discontinuity.pad": (14, 8),
        "smooth": (36, 8),
        "cuboids.top": (1, 8),
        "groove.small": (1.2, 8),
        "groove.tangent": (2, 8),
        "groove.evolving": (3.2, 8),
        "cuboids.side": (3, 8),
    }
    w, h = sizes[fid]
    return w * r, h * r


def max_tool_radius() -> float:
    """The largest R for which the features fit the block with 2R clearance (sizes and
    clearances scale with R, so the rows' needs are R times their needs at R = 1)."""
    rows = [[_footprint(fid, 1.0) for fid in row] for row in ROWS]
    need_y = sum(max(h for _, h in row) for row in rows) + 2 * (len(rows) - 1)
    need_x = max(sum(w for w, _ in row) + 2 * (len(row) - 1) for row in rows)
    return min(BLOCK[1] / need_y, BLOCK[0] / need_x)


@lru_cache(maxsize=32)
def layout(r: float) -> dict[str, tuple[float, float, float, float]]:
    """Footprint (x0, y0, x1, y1) of every feature: rows packed with 2R clearance, centred.

    Raises CadError when the features do not fit the 200 x 200 block with that clearance.
    """
    gap = 2 * r
    rows = [[(fid, *_footprint(fid, r)) for fid in row] for row in ROWS]
    heights = [max(h for _, _, h in row) for row in rows]
    total_h = sum(heights) + gap * (len(rows) - 1)
    if total_h > BLOCK[1]:
        raise CadError(
            f"tool_radius {r} mm: the feature rows need {total_h:.1f} mm along Y with 2R "
            f"clearance, the block has {BLOCK[1]:.0f} mm"
        )
    out: dict[str, tuple[float, float, float, float]] = {}
    y = (BLOCK[1] - total_h) / 2
    for row, h in zip(rows, heights, strict=True):
        total_w = sum(w for _, w, _ in row) + gap * (len(row) - 1)
        if total_w > BLOCK[0]:
            names = ", ".join(fid for fid, _, _ in row)
            raise CadError(
                f"tool_radius {r} mm: the row ({names}) needs {total_w:.1f} mm along X with "
                f"2R clearance, the block has {BLOCK[0]:.0f} mm"
            )
        x = (BLOCK[0] - total_w) / 2
        for fid, w, fh in row:
            y0 = y + (h - fh) / 2
            out[fid] = (x, y0, x + w, y0 + fh)
            x += w + gap
        y += h + gap
    return out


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
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.GeomAbs import GeomAbs_CurveType
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer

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
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.Geom import Geom_TrimmedCurve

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
    rs, rt, rho = _blend_radii(r)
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


def _pad_geometry(r, x0, y0):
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
    g = _pad_geometry(r, x0, y0)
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


# ---------------------------------------------------------------------------- labelled booleans


def _shape_list(shapes) -> TopTools_ListOfShape:
    lst = TopTools_ListOfShape()
    for s in shapes:
        lst.Append(s)
    return lst


def _labelled_boolean(
    op, args: list[tuple[TopoDS_Shape, list[str]]], tools: list[tuple[TopoDS_Shape, list[str]]], what: str
):
    """Run one Fuse/Cut with history; return the result and the base label of every face.

    `args` and `tools` are (shape, base label per face in `occ.faces` order).
    """
    op.SetArguments(_shape_list(s for s, _ in args))
    op.SetTools(_shape_list(s for s, _ in tools))
    op.SetToFillHistory(True)
    op.SetRunParallel(False)  # deterministic face order
    op.Build()
    if not op.IsDone():
        raise CadError(f"{what} failed")
    result = op.Shape()
    fmap = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(result, TopAbs_FACE, fmap)
    labels: dict[int, str] = {}
    conflicts = []
    for shape, names in [*args, *tools]:
        for f, name in zip(occ.faces(shape), names, strict=True):
            if op.IsDeleted(f):
                continue
            mods = list(op.Modified(f))
            for c in mods or [f]:
                idx = fmap.FindIndex(c)
                if idx == 0:
                    continue
                if labels.setdefault(idx, name) != name:
                    conflicts.append((labels[idx], name))
    if conflicts:
        raise CadError(f"{what}: faces with two labels: {conflicts[:5]}")
    missing = fmap.Extent() - len(labels)
    if missing:
        raise CadError(f"{what}: {missing} result faces have no label")
    result_faces = [TopoDS.Face_s(fmap.FindKey(i)) for i in range(1, fmap.Extent() + 1)]
    return result, result_faces, [labels[i] for i in range(1, fmap.Extent() + 1)]


def _finish_labels(face_list: list[TopoDS_Face], bases: list[str]) -> tuple[list[TopoDS_Face], list[FaceLabel]]:
    """Suffix the base labels shared by several faces with :k, ordered by centroid, and order
    the faces by feature (spec order) then label."""
    groups: dict[str, list[int]] = {}
    for i, b in enumerate(bases):
        groups.setdefault(b, []).append(i)
    ids = [""] * len(bases)
    for b, idx in groups.items():
        if len(idx) == 1:
            ids[idx[0]] = b
            continue
        keyed = sorted(idx, key=lambda i: tuple(round(c, 6) for c in occ.centroid(face_list[i])))
        for k, i in enumerate(keyed, start=1):
            ids[i] = f"{b}:{k}"
    order = {f.id: n for n, f in enumerate(FEATURES)}
    labels = []
    for f, fid in zip(face_list, ids, strict=True):
        feature, role = fid.split(":", 1)
        labels.append(FaceLabel(fid, feature, role, occ.surface_kind(f), FEATURE_BY_ID[feature].defect_type))
    perm = sorted(range(len(labels)), key=lambda i: (order[labels[i].feature], _natural(labels[i].id)))
    return [face_list[i] for i in perm], [labels[i] for i in perm]


def _natural(s: str):
    return [int(t) if t.isdigit() else t for t in s.replace(":", " : ").split()]


def _base_labels(p: Piece) -> list[str]:
    return [f"{p.feature}:{role}" for role in p.roles]


@lru_cache(maxsize=8)
def build_testpart(params: TestPartParams = TestPartParams()) -> TestPart:
    """The test part as one valid, labelled solid. Cached per parameters (treat as read-only)."""
    ps = pieces(params)
    adds = [(p.shape, _base_labels(p)) for p in ps if p.op == "add"]
    cuts = [(p.shape, _base_labels(p)) for p in ps if p.op == "cut"]
    fused, fused_faces, fused_names = _labelled_boolean(BRepAlgoAPI_Fuse(), adds[:1], adds[1:], "fuse of the features")
    solid, result_faces, names = _labelled_boolean(
        BRepAlgoAPI_Cut(), [(fused, fused_names)], cuts, "cut of the grooves and pockets"
    )
    solid = _single_solid(solid)
    if not occ.is_valid(solid):
        raise CadError("the test part is not a valid solid")
    face_list, labels = _finish_labels(result_faces, names)
    return TestPart(params, solid, face_list, labels)


def _single_solid(shape: TopoDS_Shape) -> TopoDS_Shape:
    from OCP.TopAbs import TopAbs_SOLID
    from OCP.TopExp import TopExp_Explorer

    exp = TopExp_Explorer(shape, TopAbs_SOLID)
    solids = []
    while exp.More():
        solids.append(exp.Current())
        exp.Next()
    if len(solids) != 1:
        raise CadError(f"the test part has {len(solids)} solids, expected one")
    return TopoDS.Solid_s(solids[0])


# ---------------------------------------------------------------------------- surface model


@lru_cache(maxsize=8)
def build_surface_model(params: TestPartParams = TestPartParams()) -> TestPart:
    """The surface-model variant: the solid's faces, except that the type-2 pad top is made
    of faces with real gaps between them, an overlap, a missing face for the holes and two
    crossing faces extended past their ridge."""
    part = build_testpart(params)
    r = params.tool_radius
    x0, y0, x1, y1 = layout(r)["discontinuity.pad"]
    g = _pad_geometry(r, x0, y0)
    top = g["top"]
    drop = {"discontinuity.crossing", "discontinuity.hole", "discontinuity.gap", "discontinuity.overlap"}
    kept = [
        (f, lab.id)
        for f, lab in zip(part.faces, part.labels, strict=True)
        if lab.feature not in drop and lab.id.split(":")[:2] != ["discontinuity.pad", "top"]
    ]
    new: list[tuple[TopoDS_Face, str]] = []
    # crossing: each plane extended 1R past the ridge (horizontally), so they cross
    ext, slope = r, math.tan(math.radians(CROSSING_ANGLE))
    xr = g["ridge_x"]
    za = lambda x: top + (x - x0) * slope
    zb = lambda x: top + (g["crossing_x1"] - x) * slope
    new.append(
        (
            occ.polygon_face(
                [(x0, y0, top), (xr + ext, y0, za(xr + ext)), (xr + ext, y1, za(xr + ext)), (x0, y1, top)]
            ),
            "discontinuity.crossing:plane:-x",
        )
    )
    new.append(
        (
            occ.polygon_face(
                [
                    (xr - ext, y0, zb(xr - ext)),
                    (g["crossing_x1"], y0, top),
                    (g["crossing_x1"], y1, top),
                    (xr - ext, y1, zb(xr - ext)),
                ]
            ),
            "discontinuity.crossing:plane:+x",
        )
    )
    # hole: the pad top from the crossing to the first gap, the pockets missing (no walls)
    (c1, w1), (c2, w2), (c3, w3) = g["gaps"]
    plate = occ.polygon_face(
        [(g["crossing_x1"], y0, top), (c1 - w1 / 2, y0, top), (c1 - w1 / 2, y1, top), (g["crossing_x1"], y1, top)]
    )
    for cx, cy, s in g["pockets"]:
        hole = occ.prism(
            occ.polygon_face(
                [
                    (cx - s / 2, cy - s / 2, top - 1),
                    (cx + s / 2, cy - s / 2, top - 1),
                    (cx + s / 2, cy + s / 2, top - 1),
                    (cx - s / 2, cy + s / 2, top - 1),
                ]
            ),
            (0, 0, 2),
        )
        plate = occ.faces(BRepAlgoAPI_Cut(plate, hole).Shape())[0]
    new.append((plate, "discontinuity.hole:top"))
    # gaps: strips between the slots; the last strip is the lower face of the overlap
    xo_upper, xo_lower_end = g["overlap"]
    strips = [(c1 + w1 / 2, c2 - w2 / 2), (c2 + w2 / 2, c3 - w3 / 2)]
    for k, (a, b) in enumerate(strips, start=1):
        new.append(
            (occ.polygon_face([(a, y0, top), (b, y0, top), (b, y1, top), (a, y1, top)]), f"discontinuity.gap:strip:{k}")
        )
    new.append(
        (
            occ.polygon_face(
                [(c3 + w3 / 2, y0, top), (xo_lower_end, y0, top), (xo_lower_end, y1, top), (c3 + w3 / 2, y1, top)]
            ),
            "discontinuity.overlap:lower",
        )
    )
    zu = top + OVERLAP_RISE
    new.append(
        (
            occ.polygon_face([(xo_upper, y0, zu), (x1, y0, zu), (x1, y1, zu), (xo_upper, y1, zu)]),
            "discontinuity.overlap:upper",
        )
    )
    all_faces = kept + new
    # all faces in one open shell, not sewn: STEP writes a shell-based surface model and
    # XCAF keeps every face name (bare faces in a compound lose some of them)
    shell = TopoDS_Shell()
    builder = BRep_Builder()
    builder.MakeShell(shell)
    for f, _ in all_faces:
        builder.Add(shell, f)
    labels = []
    for f, fid in all_faces:
        feature, role = fid.split(":", 1)
        labels.append(FaceLabel(fid, feature, role, occ.surface_kind(f), FEATURE_BY_ID[feature].defect_type))
    return TestPart(params, shell, [f for f, _ in all_faces], labels, is_solid=False)


# the largest R the service offers, rounded down to a micrometre so that it stays within
# max_tool_radius() when written out and read back
MAX_TOOL_RADIUS = math.floor(max_tool_radius() * 1e6) / 1e6
