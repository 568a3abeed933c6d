"""Thin helpers over OCP: building faces and solids, and reading faces back.

Every OpenCascade status is checked here and turned into a `CadError` that says what failed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Surface
from OCP.BRepBuilderAPI import (
    BRepBuilderAPI_MakeFace,
    BRepBuilderAPI_MakePolygon,
    BRepBuilderAPI_MakeSolid,
    BRepBuilderAPI_Sewing,
)
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepGProp import BRepGProp
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakePrism
from OCP.GeomAbs import GeomAbs_SurfaceType
from OCP.GeomLProp import GeomLProp_SLProps
from OCP.gp import gp_Pnt, gp_Vec
from OCP.GProp import GProp_GProps
from OCP.Message import Message, Message_Gravity
from OCP.ShapeFix import ShapeFix_Solid
from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED, TopAbs_SHELL
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS, TopoDS_Face, TopoDS_Shape

from cad.errors import CadError

Point = Sequence[float]


SURFACE_KINDS = {
    GeomAbs_SurfaceType.GeomAbs_Plane: "plane",
    GeomAbs_SurfaceType.GeomAbs_Cylinder: "cylinder",
    GeomAbs_SurfaceType.GeomAbs_Cone: "cone",
    GeomAbs_SurfaceType.GeomAbs_Sphere: "sphere",
    GeomAbs_SurfaceType.GeomAbs_Torus: "torus",
    GeomAbs_SurfaceType.GeomAbs_BezierSurface: "bezier",
    GeomAbs_SurfaceType.GeomAbs_BSplineSurface: "bspline",
    GeomAbs_SurfaceType.GeomAbs_SurfaceOfRevolution: "revolution",
    GeomAbs_SurfaceType.GeomAbs_SurfaceOfExtrusion: "extrusion",
    GeomAbs_SurfaceType.GeomAbs_OffsetSurface: "offset",
    GeomAbs_SurfaceType.GeomAbs_OtherSurface: "other",
}


def faces(shape: TopoDS_Shape) -> list[TopoDS_Face]:
    """Faces of `shape` in the explorer's (deterministic) order."""
    out = []
    exp = TopExp_Explorer(shape, TopAbs_FACE)
    while exp.More():
        out.append(TopoDS.Face_s(exp.Current()))
        exp.Next()
    return out


def surface_kind(face: TopoDS_Face) -> str:
    return SURFACE_KINDS[BRepAdaptor_Surface(face, True).GetType()]


def area(face: TopoDS_Shape) -> float:
    props = GProp_GProps()
    BRepGProp.SurfaceProperties_s(face, props)
    return props.Mass()


def centroid(shape: TopoDS_Shape) -> tuple[float, float, float]:
    props = GProp_GProps()
    BRepGProp.SurfaceProperties_s(shape, props)
    c = props.CentreOfMass()
    return (c.X(), c.Y(), c.Z())


def volume(shape: TopoDS_Shape) -> float:
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, props)
    return props.Mass()


def outward_normal(face: TopoDS_Face, u: float, v: float) -> tuple[float, float, float]:
    """Unit normal of `face` at (u, v), pointing out of the solid (face orientation applied)."""
    surf = BRep_Tool.Surface_s(face)
    props = GeomLProp_SLProps(surf, u, v, 1, 1e-9)
    if not props.IsNormalDefined():
        raise CadError(f"normal undefined at (u={u}, v={v})")
    n = props.Normal()
    s = -1.0 if face.Orientation() == TopAbs_REVERSED else 1.0
    return (s * n.X(), s * n.Y(), s * n.Z())


def is_valid(shape: TopoDS_Shape) -> bool:
    return bool(BRepCheck_Analyzer(shape).IsValid())


def pnt(p: Point) -> gp_Pnt:
    return gp_Pnt(float(p[0]), float(p[1]), float(p[2]))


def polygon_face(points: Iterable[Point]) -> TopoDS_Face:
    """A planar face bounded by the closed polygon through `points`."""
    poly = BRepBuilderAPI_MakePolygon()
    for p in points:
        poly.Add(pnt(p))
    poly.Close()
    if not poly.IsDone():
        raise CadError("polygon wire failed")
    mk = BRepBuilderAPI_MakeFace(poly.Wire(), True)
    if not mk.IsDone():
        raise CadError(f"planar face failed (error {mk.Error()})")
    return mk.Face()


def box(x0: float, y0: float, z0: float, x1: float, y1: float, z1: float) -> TopoDS_Shape:
    if not (x1 > x0 and y1 > y0 and z1 > z0):
        raise CadError(f"empty box {(x0, y0, z0, x1, y1, z1)}")
    return BRepPrimAPI_MakeBox(gp_Pnt(x0, y0, z0), gp_Pnt(x1, y1, z1)).Shape()


def prism(face: TopoDS_Face, d: Point) -> TopoDS_Shape:
    mk = BRepPrimAPI_MakePrism(face, gp_Vec(*map(float, d)))
    if not mk.IsDone():
        raise CadError("prism failed")
    return mk.Shape()


def sew_solid(face_list: Sequence[TopoDS_Shape], tol: float = 1e-6) -> TopoDS_Shape:
    """Sew faces into a closed shell and make a valid solid of it (outward oriented)."""
    sew = BRepBuilderAPI_Sewing(tol)
    for f in face_list:
        sew.Add(f)
    sew.Perform()
    sewed = sew.SewedShape()
    exp = TopExp_Explorer(sewed, TopAbs_SHELL)
    if not exp.More():
        raise CadError("sewing gave no shell")
    shell = TopoDS.Shell_s(exp.Current())
    mk = BRepBuilderAPI_MakeSolid(shell)
    if not mk.IsDone():
        raise CadError("solid from shell failed")
    fix = ShapeFix_Solid(mk.Solid())
    fix.Perform()
    solid = fix.Solid()
    if not is_valid(solid):
        raise CadError("sewn solid is not valid")
    if volume(solid) <= 0:
        raise CadError("sewn solid has non-positive volume")
    return solid


def deg(a: float) -> float:
    return math.radians(a)


def _quiet_occ() -> None:
    """OCC's STEP translators print transfer statistics to stdout; keep only failures."""

    printers = Message.DefaultMessenger_s().Printers()
    for i in range(1, printers.Length() + 1):
        printers.Value(i).SetTraceLevel(Message_Gravity.Message_Fail)


_quiet_occ()
