"""STEP files of parts the tests build with CadQuery: every surface kind, several units, and
the broken files a customer sends by mistake."""

from __future__ import annotations

import os
import tempfile

import cadquery as cq
from OCP.BRepPrimAPI import BRepPrimAPI_MakePrism
from OCP.gp import gp_Vec
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.Interface import Interface_Static
from OCP.STEPControl import STEPControl_Controller, STEPControl_StepModelType, STEPControl_Writer
from OCP.TopoDS import TopoDS_Shape


def step_of(shape: TopoDS_Shape | cq.Shape | cq.Workplane, unit: str = "MM") -> bytes:
    """The STEP (AP214) bytes of a shape in mm, written in `unit` (MM, INCH, M, ...)."""
    if isinstance(shape, cq.Workplane):
        shape = shape.val()
    if isinstance(shape, cq.Shape):
        shape = shape.wrapped
    STEPControl_Controller.Init_s()  # first: its first call sets the statics to their defaults
    Interface_Static.SetCVal_s("write.step.schema", "AP214IS")
    Interface_Static.SetCVal_s("write.step.unit", unit)
    try:
        writer = STEPControl_Writer()
        writer.Transfer(shape, STEPControl_StepModelType.STEPControl_AsIs)
        return written(writer)
    finally:
        Interface_Static.SetCVal_s("write.step.unit", "MM")


def written(writer) -> bytes:
    """The bytes a STEP writer (STEPControl's or STEPCAFControl's) writes, through a temporary file."""
    fd, path = tempfile.mkstemp(suffix=".step")
    os.close(fd)
    try:
        assert writer.Write(path) == IFSelect_ReturnStatus.IFSelect_RetDone
        with open(path, "rb") as f:
            return f.read()
    finally:
        os.unlink(path)


def plate() -> cq.Workplane:
    """A 120 x 80 x 20 mm plate with a filleted pocket (planes, cylinders), a counterbored
    hole and a spherical dome: planes, cylinders and a sphere."""
    body = cq.Workplane("XY").box(120, 80, 20, centered=False)
    pocket = cq.Workplane("XY").box(40, 30, 8, centered=False).translate((10, 25, 12)).edges("|Z").fillet(4)
    hole = cq.Workplane("XY").circle(4).extrude(20).translate((90, 40, 0))
    bore = cq.Workplane("XY").circle(7).extrude(4).translate((90, 40, 16))
    dome = (
        cq.Workplane("XY")
        .sphere(15)
        .translate((90, 15, 10))
        .intersect(cq.Workplane("XY").box(40, 40, 15, centered=(True, True, False)).translate((90, 15, 20)))
    )
    return body.cut(pocket).cut(hole).cut(bore).union(dome)


def free_form() -> cq.Workplane:
    """A 60 x 40 block whose top is a B-spline surface through a grid of heights (9 to 13 mm)."""
    pts = [[cq.Vector(x, y, 10 + 3 * ((x - 30) / 30) ** 2 - 2 * ((y - 20) / 20) ** 2) for x in (0, 20, 40, 60)]
           for y in (0, 13, 27, 40)]  # fmt: skip
    top = cq.Face.makeSplineApprox(pts)
    above = cq.Solid(BRepPrimAPI_MakePrism(top.wrapped, gp_Vec(0, 0, 30)).Shape())
    return cq.Workplane("XY").box(60, 40, 30, centered=False).cut(cq.Workplane().add(above))


def torus_ring() -> cq.Workplane:
    """A torus (tube 4 mm, 20 mm from its axis) standing on a plate: a torus and a cone (its
    chamfered foot)."""
    ring = cq.Solid.makeTorus(20, 4, pnt=cq.Vector(30, 30, 6))
    foot = cq.Solid.makeCone(12, 8, 6, pnt=cq.Vector(30, 30, 0))
    return (
        cq.Workplane("XY")
        .box(60, 60, 4, centered=False)
        .union(cq.Workplane().add(ring))
        .union(cq.Workplane().add(foot))
    )


def labelled_step(shape: cq.Workplane, names: dict[int, str], colours: dict[int, str] | None = None) -> bytes:
    """The STEP (AP214, mm) of a shape whose faces k (the explorer's order) are named names[k]
    and coloured colours[k] (#rrggbb), as a CAD system writes a model's face names and colours."""
    from OCP.Quantity import Quantity_Color
    from OCP.STEPCAFControl import STEPCAFControl_Controller, STEPCAFControl_Writer
    from OCP.TCollection import TCollection_ExtendedString
    from OCP.TDataStd import TDataStd_Name
    from OCP.TDocStd import TDocStd_Document
    from OCP.XCAFDoc import XCAFDoc_ColorType, XCAFDoc_DocumentTool

    from cad.occ import faces

    solid = shape.val().wrapped
    STEPCAFControl_Controller.Init_s()
    doc = TDocStd_Document(TCollection_ExtendedString("MDTV-XCAF"))
    tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    colour_tool = XCAFDoc_DocumentTool.ColorTool_s(doc.Main())
    root = tool.AddShape(solid, False)
    for k, face in enumerate(faces(solid)):
        if k not in names and k not in (colours or {}):
            continue
        sub = tool.AddSubShape(root, face)
        if k in names:
            TDataStd_Name.Set_s(sub, TCollection_ExtendedString(names[k]))
        if colours and k in colours:
            c = Quantity_Color()
            assert Quantity_Color.ColorFromHex_s(colours[k], c)
            colour_tool.SetColor(sub, c, XCAFDoc_ColorType.XCAFDoc_ColorSurf)
    Interface_Static.SetIVal_s("write.stepcaf.subshapes.name", 1)
    Interface_Static.SetCVal_s("write.step.unit", "MM")
    Interface_Static.SetCVal_s("write.step.schema", "AP214IS")
    writer = STEPCAFControl_Writer()
    writer.SetNameMode(True)
    assert writer.Transfer(doc)
    return written(writer)


def revolved_and_extruded() -> cq.Workplane:
    """A plate carrying a knob whose side is a spline profile revolved by 270° (a surface of revolution)
    and a ridge whose top is a spline extruded along Y (a surface of linear extrusion)."""
    base = cq.Workplane("XY").box(80, 50, 5, centered=False)
    profile = (
        cq.Workplane("XZ", origin=(20, 25, 0))
        .moveTo(0, 5)
        .lineTo(12, 5)
        .spline([(10, 9), (6, 13), (3, 16)], includeCurrent=True)
        .lineTo(0, 16)
        .close()
        .revolve(270, (0, 0, 0), (0, 1, 0))
    )
    ridge = (
        cq.Workplane("XZ", origin=(0, 5, 0))
        .moveTo(42, 5)
        .spline([(50, 11), (60, 14), (70, 9), (76, 5)], includeCurrent=True)
        .close()
        .extrude(-40)
    )
    return base.union(profile).union(ridge)


def tilted_boss() -> cq.Workplane:
    """A block with a round boss (R 11.5) whose axis leans 60° from the vertical, bored (R 8)
    from its end: the bore's rim is a tilted circle, which a ball over the opening touches at
    grazing reach while the circle rises beyond it (as a cast housing's bosses are)."""
    base = cq.Workplane("XY").box(60, 40, 20, centered=False)
    axis = cq.Vector(0.866025403784, 0, 0.5)
    boss = cq.Solid.makeCylinder(11.5, 22, pnt=cq.Vector(20, 20, 12), dir=axis)
    bore = cq.Solid.makeCylinder(8, 10, pnt=cq.Vector(20, 20, 12) + axis * 12, dir=axis)
    return base.union(cq.Workplane().add(boss)).cut(cq.Workplane().add(bore))
