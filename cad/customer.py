"""A customer's own model: a STEP file (AP203, AP214, AP242) read into one labelled B-rep in
millimetres and described as the service keeps it (`PartRecord`): the length unit the file
declared, the tight box, the faces by kind with their ids, the solids, BRepCheck's verdict and
the warnings a CAM engineer should read before trusting a check against it.

A face's id is its STEP name where the file gives one (AP214/AP242 face names, as the test
part writes them), else `face:<n>`, n its place in the explorer's order: the same file gives the
same ids on every upload. A face's feature is what groups it for the statistics: its name's
part before the first `:` (`pocket:floor` is of `pocket`, as the test part's ids are), else its
colour as a group (`colour:#rrggbb`), else `part`. Refusals are `CadError`s that say what the
file holds instead.

`labelled(part, origin)` is the model as the checking means take it (faces and their labels,
like the test part's), moved so that the program zero, `origin` in model coordinates, is 0."""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections import Counter
from dataclasses import asdict, dataclass, field

import numpy as np
from OCP.Bnd import Bnd_Box
from OCP.BRep import BRep_Tool
from OCP.BRepBndLib import BRepBndLib
from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepTools import BRepTools
from OCP.gp import gp_Trsf, gp_Vec
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.Interface import Interface_Static
from OCP.Quantity import Quantity_Color
from OCP.ShapeCustom import ShapeCustom
from OCP.STEPCAFControl import STEPCAFControl_Controller, STEPCAFControl_Reader
from OCP.TCollection import TCollection_ExtendedString
from OCP.TColStd import TColStd_SequenceOfAsciiString
from OCP.TDataStd import TDataStd_Name
from OCP.TDF import TDF_LabelSequence
from OCP.TDocStd import TDocStd_Document
from OCP.TopAbs import TopAbs_FACE, TopAbs_SHELL, TopAbs_SOLID
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS, TopoDS_Face, TopoDS_Shape
from OCP.XCAFDoc import XCAFDoc_ColorType, XCAFDoc_DocumentTool

from cad.errors import CadError, PartTooLarge
from cad.faces import bspline_surface
from cad.limits import PartLimits
from cad.occ import faces, surface_kind
from cad.testpart import FaceLabel

# the length units STEP files declare, as OpenCascade names them, and their millimetres
UNITS_MM = {
    "millimetre": 1.0, "mm": 1.0, "centimetre": 10.0, "cm": 10.0, "metre": 1000.0, "m": 1000.0,
    "kilometre": 1e6, "km": 1e6, "micrometre": 1e-3, "micron": 1e-3,
    "inch": 25.4, "in": 25.4, "foot": 304.8, "ft": 304.8,
}  # fmt: skip
CLOSED_FORM = ("plane", "cylinder", "cone", "sphere", "torus", "bspline")  # the kernels' own kinds
CONVERSION_TOLERANCE = 1e-6  # mm: a converted kind straying more is said in the part's warnings
CONVERSION_SAMPLES = 13  # per parameter direction, on the face's range


@dataclass
class PartRecord:
    """A part as the service describes it (its JSON is the part's record)."""

    id: str  # the sha256 of the file's bytes, first 32 hex digits: the same file, the same part
    name: str
    unit: str  # the length unit the file declared
    unit_mm: float  # millimetres in one of it (the model is kept in mm)
    box: list[float]  # x0, y0, z0, x1, y1, z1 (mm, tight)
    faces: int
    faces_by_kind: dict[str, int]
    solids: int
    shells: int
    valid: bool  # BRepCheck_Analyzer on the whole shape
    face_ids: list[str]  # per face, in the explorer's order
    named_faces: int  # faces the file names
    face_features: list[str] = field(default_factory=list)  # per face: its feature (the module's doc)
    # per kind the kernels convert to B-spline (Bézier, revolution, extrusion, offset, ...): the
    # largest distance measured between a face and its conversion, mm
    converted: dict[str, float] = field(default_factory=dict)
    features: list[dict] = field(default_factory=list)  # {id, faces, by}: by name, colour or neither
    warnings: list[str] = field(default_factory=list)

    def as_json(self) -> dict:
        return asdict(self)


@dataclass
class CustomerPart:
    """The model in mm and its record."""

    shape: TopoDS_Shape
    record: PartRecord
    face_list: list[TopoDS_Face]
    kernel_shape: TopoDS_Shape  # the same with the kinds the kernels do not solve made B-splines (for_kernels)


@dataclass
class LabelledModel:
    """A customer's model as the checking means take it: `faces[i]` carries `labels[i]` (the
    test part's TestPart has the same fields), in program coordinates."""

    shape: TopoDS_Shape
    faces: list[TopoDS_Face]
    labels: list[FaceLabel]
    origin: tuple[float, float, float]
    is_solid: bool = True


def labelled(part: CustomerPart, origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> LabelledModel:
    """The model as the kernels take it (for_kernels) moved by -origin (origin: where the
    program zero is, in model coordinates), its faces labelled with the record's ids and
    features (and the kinds the file gave them)."""
    shape = part.kernel_shape
    if any(origin):
        t = gp_Trsf()
        t.SetTranslation(gp_Vec(-origin[0], -origin[1], -origin[2]))
        shape = BRepBuilderAPI_Transform(shape, t, True).Shape()  # a copy: the geometry itself moved
    moved = faces(shape)
    rec = part.record
    labels = [
        FaceLabel(fid, feat, fid, surface_kind(f), None)
        for fid, feat, f in zip(rec.face_ids, rec.face_features, part.face_list, strict=True)
    ]
    return LabelledModel(shape, moved, labels, tuple(map(float, origin)))  # type: ignore[arg-type]


def part_id(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:32]


def _declared_unit(reader: STEPCAFControl_Reader) -> str:
    lengths, angles, solid_angles = (TColStd_SequenceOfAsciiString() for _ in range(3))
    reader.ChangeReader().FileUnits(lengths, angles, solid_angles)
    names = {lengths.Value(i).ToCString().strip().lower() for i in range(1, lengths.Length() + 1)}
    if not names:
        raise CadError("the file declares no length unit: its numbers cannot be read as lengths")
    if len(names) > 1:
        raise CadError(f"the file declares several length units ({', '.join(sorted(names))}): give one")
    unit = names.pop()
    if unit not in UNITS_MM:
        raise CadError(f"the file's length unit {unit!r} is not one this service converts to mm")
    return unit


def _no_fails(reader: STEPCAFControl_Reader) -> None:
    """CadError when an entity of the file could not be read (OpenCascade skips it and reads on:
    a face or a unit of it would be silently missing)."""
    checks = reader.ChangeReader().WS().ModelCheckList()
    if checks.IsEmpty(True):
        return
    fails: list[str] = []
    checks.Start()
    while checks.More():
        c = checks.Value()
        if c.HasFailed():
            where = f"entity #{checks.Number()}" if checks.Number() > 0 else "its syntax"
            fails.append(f"{where}: {c.CFail(1) if c.NbFails() else 'unreadable'}")
        checks.Next()
    if fails:
        raise CadError(f"the STEP file cannot be read whole: {len(fails)} problems ({fails[0]})")


def _names(doc: TDocStd_Document) -> tuple[TopoDS_Shape, dict[int, str], int]:
    """The one top-level shape and the names of its faces (by the face's hash)."""
    tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    free = TDF_LabelSequence()
    tool.GetFreeShapes(free)
    if free.Length() == 0:
        raise CadError("the file holds no shape")
    if free.Length() > 1:
        raise CadError(f"the file holds {free.Length()} top-level shapes (an assembly?): send one part")
    root = free.Value(1)
    shape = tool.GetShape_s(root)
    subs = TDF_LabelSequence()
    tool.GetSubShapes_s(root, subs)
    names: dict[int, str] = {}
    for i in range(1, subs.Length() + 1):
        lab = subs.Value(i)
        if not lab.IsAttribute(TDataStd_Name.GetID_s()):  # FindAttribute on a label without one crashes
            continue
        attr = TDataStd_Name()
        if lab.FindAttribute(TDataStd_Name.GetID_s(), attr):
            sub = tool.GetShape_s(lab)
            if sub.ShapeType() == TopAbs_FACE:
                names[hash(TopoDS.Face_s(sub))] = attr.Get().ToExtString()
    return shape, names, free.Length()


def _colours(doc: TDocStd_Document, face_list: list[TopoDS_Face]) -> list[str | None]:
    """Each face's own surface colour as #rrggbb, or None (a colour of the whole solid groups
    nothing: it is every face's)."""
    tool = XCAFDoc_DocumentTool.ColorTool_s(doc.Main())
    out: list[str | None] = []
    for f in face_list:
        c = Quantity_Color()
        found = tool.GetColor(f, XCAFDoc_ColorType.XCAFDoc_ColorSurf, c) or tool.GetColor(
            f, XCAFDoc_ColorType.XCAFDoc_ColorGen, c
        )
        out.append(Quantity_Color.ColorToHex_s(c).ToCString().lower() if found else None)
    return out


def for_kernels(shape: TopoDS_Shape, kinds: list[str]) -> TopoDS_Shape:
    """The shape the kernels take: its surfaces of revolution, of extrusion and offset surfaces
    made B-splines in the same parameters, their pcurves with them (OpenCascade's
    ShapeCustom: exact for an extrusion, within 1e-8 mm of a revolution); the shape itself
    when it has none."""
    if all(k in CLOSED_FORM or k == "bezier" for k in kinds):
        return shape
    return ShapeCustom.ConvertToBSpline_s(shape, True, True, True, False)


def conversions(originals: list[TopoDS_Face], converted: list[TopoDS_Face], kinds: list[str]) -> dict[str, float]:
    """Per kind the kernels see as a B-spline made from it (for_kernels, cad.faces.bspline_surface),
    the largest distance between a face and what the kernels take for it at the same
    parameters, on a CONVERSION_SAMPLES² grid over the face's range."""
    out: dict[str, float] = {}
    for face, conv, kind in zip(originals, converted, kinds, strict=True):
        if kind in CLOSED_FORM:
            continue
        original, bs = BRep_Tool.Surface_s(face), bspline_surface(conv)
        u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
        gap = max(
            original.Value(float(u), float(v)).Distance(bs.Value(float(u), float(v)))
            for u in np.linspace(u0, u1, CONVERSION_SAMPLES)
            for v in np.linspace(v0, v1, CONVERSION_SAMPLES)
        )
        out[kind] = max(out.get(kind, 0.0), float(gap))
    return out


def feature_of(face_id: str, named: bool, colour: str | None) -> str:
    """A face's feature (the module's doc)."""
    if named:
        return face_id.split(":", 1)[0] or face_id
    if colour:
        return f"colour:{colour}"
    return "part"


def features_of(face_features: list[str], by: dict[str, str]) -> list[dict]:
    """The features in their first face's order, with their face counts."""
    counts = Counter(face_features)
    return [{"id": f, "faces": counts[f], "by": by[f]} for f in dict.fromkeys(face_features)]


def _count(shape: TopoDS_Shape, kind) -> int:
    n, exp = 0, TopExp_Explorer(shape, kind)
    while exp.More():
        n += 1
        exp.Next()
    return n


def read_customer_part(data: bytes, name: str = "part", limits: PartLimits | None = None) -> CustomerPart:
    """The model of a STEP file's bytes, in mm, described; CadError saying why it cannot be
    one part to check against (not STEP, truncated, no solid, several, too big)."""
    limits = limits or PartLimits()
    if len(data) > limits.max_bytes:
        raise PartTooLarge("max_part_bytes", f"the file is {len(data):,} bytes, over the limit of {limits.max_bytes:,}")
    if not data.lstrip()[:13].upper().startswith(b"ISO-10303-21"):
        raise CadError("not a STEP file: it does not begin with ISO-10303-21")
    if b"END-ISO-10303-21" not in data[-4096:].upper():
        raise CadError("the STEP file is truncated: it has no END-ISO-10303-21")
    fd, tmp = tempfile.mkstemp(suffix=".step")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        STEPCAFControl_Controller.Init_s()  # first: its first call sets the statics to their defaults
        Interface_Static.SetIVal_s("read.stepcaf.subshapes.name", 1)
        Interface_Static.SetCVal_s("xstep.cascade.unit", "MM")
        doc = TDocStd_Document(TCollection_ExtendedString("MDTV-XCAF"))
        reader = STEPCAFControl_Reader()
        reader.SetNameMode(True)
        if reader.ReadFile(tmp) != IFSelect_ReturnStatus.IFSelect_RetDone:
            raise CadError("the STEP file cannot be read (its syntax is broken)")
        _no_fails(reader)
        unit = _declared_unit(reader)
        if not reader.Transfer(doc):
            raise CadError("the STEP file holds no shape OpenCascade can transfer")
    finally:
        os.unlink(tmp)
    shape, named, _ = _names(doc)
    solids, shells = _count(shape, TopAbs_SOLID), _count(shape, TopAbs_SHELL)
    face_list = faces(shape)
    if not face_list:
        raise CadError("the file holds no face")
    if len(face_list) > limits.max_faces:
        raise PartTooLarge(
            "max_part_faces", f"the part has {len(face_list):,} faces, over the limit of {limits.max_faces:,}"
        )
    warnings: list[str] = []
    if solids == 0:
        raise CadError(f"the file holds no solid ({shells} shells, {len(face_list)} faces): send the solid model")
    if solids > 1:
        raise CadError(f"the file holds {solids} solids: send one part (or fuse them)")
    box = Bnd_Box()
    BRepBndLib.AddOptimal_s(shape, box, False, False)
    x0, y0, z0, x1, y1, z1 = box.Get()
    extent = max(x1 - x0, y1 - y0, z1 - z0)
    if not extent > 0:
        raise CadError("the part has no extent")
    if extent > limits.max_extent_mm:
        raise PartTooLarge(
            "max_part_extent_mm",
            f"the part is {extent:,.0f} mm long, over {limits.max_extent_mm:,.0f} mm: is its unit ({unit}) right?",
        )
    valid = BRepCheck_Analyzer(shape).IsValid()
    if not valid:
        warnings.append("BRepCheck finds the solid invalid: deviations near its faulty faces may not be exact")
    kinds = [surface_kind(f) for f in face_list]
    by_kind = dict(sorted(Counter(kinds).items()))
    kernel_shape = for_kernels(shape, kinds)
    kernel_faces = faces(kernel_shape)
    if len(kernel_faces) != len(face_list):
        raise CadError("the part's surfaces cannot be made B-splines face for face")
    converted = conversions(face_list, kernel_faces, kinds)
    for kind, gap in converted.items():
        if gap > CONVERSION_TOLERANCE:
            warnings.append(
                f"faces of kind {kind} are checked as B-splines converted from them, which stray up to "
                f"{gap:.2g} mm from them: deviations there are that much less exact"
            )
    ids: list[str] = []
    feats: list[str] = []
    by: dict[str, str] = {}
    seen: Counter[str] = Counter()
    for k, (f, colour) in enumerate(zip(face_list, _colours(doc, face_list), strict=True)):
        label = named.get(hash(f), "").strip()
        if label:
            seen[label] += 1
            label = label if seen[label] == 1 else f"{label}:{seen[label]}"
        ids.append(label or f"face:{k}")
        feats.append(feature_of(ids[-1], bool(label), colour))
        by.setdefault(feats[-1], "name" if label else "colour" if colour else "none")
    record = PartRecord(
        id=part_id(data),
        name=name[:200],
        unit=unit,
        unit_mm=UNITS_MM[unit],
        box=[round(v, 6) + 0.0 for v in (x0, y0, z0, x1, y1, z1)],
        faces=len(face_list),
        faces_by_kind=by_kind,
        solids=solids,
        shells=shells,
        valid=valid,
        face_ids=ids,
        named_faces=sum(1 for f in face_list if named.get(hash(f))),
        face_features=feats,
        converted=converted,
        features=features_of(feats, by),
        warnings=warnings,
    )
    return CustomerPart(shape, record, face_list, kernel_shape)
