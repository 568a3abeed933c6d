"""Exports of a labelled part: STEP with face names (XCAF), binary STL, feature map JSON,
and a rendered picture. STEP is read back by `read_step`, names included."""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from OCP.Bnd import Bnd_Box
from OCP.BRep import BRep_Tool
from OCP.BRepBndLib import BRepBndLib
from OCP.BRepMesh import BRepMesh_IncrementalMesh
from OCP.BRepTools import BRepTools
from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.Interface import Interface_Static
from OCP.STEPCAFControl import STEPCAFControl_Controller, STEPCAFControl_Reader, STEPCAFControl_Writer
from OCP.STEPControl import STEPControl_StepModelType
from OCP.TCollection import TCollection_ExtendedString
from OCP.TDataStd import TDataStd_Name
from OCP.TDF import TDF_LabelSequence
from OCP.TDocStd import TDocStd_Document
from OCP.TopAbs import TopAbs_REVERSED
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Face, TopoDS_Shape
from OCP.XCAFDoc import XCAFDoc_DocumentTool
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from cad import occ
from cad.errors import CadError
from cad.testpart import TestPart

if TYPE_CHECKING:
    from cad.customer import LabelledModel

STEP_SCHEMA = "AP214IS"


def _xcaf_doc() -> TDocStd_Document:
    STEPCAFControl_Controller.Init_s()
    return TDocStd_Document(TCollection_ExtendedString("MDTV-XCAF"))


def write_step(part: TestPart, path: str | os.PathLike, name: str = "millcert-testpart") -> None:
    """STEP (AP214, mm) with every face named by its label."""
    if part.is_solid and not occ.is_valid(part.shape):
        raise CadError("refusing to export an invalid solid")
    doc = _xcaf_doc()
    tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    root = tool.AddShape(part.shape, False)
    TDataStd_Name.Set_s(root, TCollection_ExtendedString(name))
    for face, label in zip(part.faces, part.labels, strict=True):
        sub = tool.AddSubShape(root, face)
        if sub.IsNull():
            raise CadError(f"face {label.id} is not a sub-shape of the part")
        TDataStd_Name.Set_s(sub, TCollection_ExtendedString(label.id))
    Interface_Static.SetIVal_s("write.stepcaf.subshapes.name", 1)
    Interface_Static.SetCVal_s("write.step.unit", "MM")
    Interface_Static.SetCVal_s("write.step.schema", STEP_SCHEMA)
    writer = STEPCAFControl_Writer()
    writer.SetNameMode(True)
    if not writer.Transfer(doc, STEPControl_StepModelType.STEPControl_AsIs):
        raise CadError("STEP transfer failed")
    if writer.Write(str(path)) != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise CadError(f"failed to write STEP file {path}")


def step_bytes(part: TestPart) -> bytes:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "part.step"
        write_step(part, p)
        return p.read_bytes()


@dataclass
class ImportedStep:
    shape: TopoDS_Shape
    face_names: list[tuple[TopoDS_Face, str]]


def read_step(path: str | os.PathLike) -> ImportedStep:
    """Read a STEP file with its face names (as written by `write_step`)."""
    doc = _xcaf_doc()
    Interface_Static.SetIVal_s("read.stepcaf.subshapes.name", 1)
    reader = STEPCAFControl_Reader()
    reader.SetNameMode(True)
    if reader.ReadFile(str(path)) != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise CadError(f"failed to read STEP file {path}")
    if not reader.Transfer(doc):
        raise CadError(f"failed to transfer STEP file {path}")
    tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    free = TDF_LabelSequence()
    tool.GetFreeShapes(free)
    if free.Length() != 1:
        raise CadError(f"{path}: expected one top-level shape, found {free.Length()}")
    root = free.Value(1)
    shape = tool.GetShape_s(root)
    subs = TDF_LabelSequence()
    tool.GetSubShapes_s(root, subs)
    names = []
    for i in range(1, subs.Length() + 1):
        lab = subs.Value(i)
        attr = TDataStd_Name()
        if not lab.FindAttribute(TDataStd_Name.GetID_s(), attr):
            continue
        sub = tool.GetShape_s(lab)
        if sub.ShapeType().name == "TopAbs_FACE":
            names.append((TopoDS.Face_s(sub), attr.Get().ToExtString()))
    return ImportedStep(shape, names)


# ---------------------------------------------------------------------------- mesh


@dataclass
class Mesh:
    """A triangle mesh of a labelled part.

    vertices : (n, 3) float64, mm, shared between faces
    triangles : (m, 3) int64, counter-clockwise seen from outside
    face_index : (m,) int64, index into part.faces / part.labels
    """

    vertices: np.ndarray
    triangles: np.ndarray
    face_index: np.ndarray
    unmeshed: list[str] = field(default_factory=list)  # faces left out (mesh(skip_unmeshed=True))


def mesh(
    part: TestPart | LabelledModel, tolerance: float = 0.01, angle_deg: float = 5.0, skip_unmeshed: bool = False
) -> Mesh:
    """Triangulate with chordal `tolerance` (mm) and `angle_deg`; watertight for a solid.

    Vertices on shared edges are merged exactly (BRepMesh places them from the same edge
    discretisation); zero-area triangles (e.g. at a sphere's pole) are dropped.
    """
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise CadError(f"chordal tolerance must be > 0 mm, got {tolerance}")
    if not (math.isfinite(angle_deg) and 0 < angle_deg <= 90):
        raise CadError(f"angle must be in (0, 90] degrees, got {angle_deg}")
    BRepTools.Clean_s(part.shape)
    mk = BRepMesh_IncrementalMesh(part.shape, tolerance, False, math.radians(angle_deg), False)
    mk.Perform()
    if not mk.IsDone():
        raise CadError("meshing failed")
    pts, tris, owner = [], [], []
    unmeshed: list[str] = []
    offset = 0
    for i, face in enumerate(part.faces):
        loc = TopLoc_Location()
        tri = BRep_Tool.Triangulation_s(face, loc)
        if tri is None:
            if skip_unmeshed:  # a customer's sliver BRepMesh leaves bare (Mesh.unmeshed says which)
                unmeshed.append(part.labels[i].id)
                continue
            raise CadError(f"face {part.labels[i].id} has no triangulation")
        trsf = loc.Transformation()
        n = tri.NbNodes()
        xyz = np.empty((n, 3))
        for k in range(1, n + 1):
            p = tri.Node(k).Transformed(trsf)
            xyz[k - 1] = (p.X(), p.Y(), p.Z())
        t = np.empty((tri.NbTriangles(), 3), dtype=np.int64)
        for k in range(1, tri.NbTriangles() + 1):
            t[k - 1] = tri.Triangle(k).Get()
        t -= 1
        if face.Orientation() == TopAbs_REVERSED:
            t = t[:, ::-1]
        pts.append(xyz)
        tris.append(t + offset)
        owner.append(np.full(len(t), i, dtype=np.int64))
        offset += n
    xyz = np.concatenate(pts)
    t = np.concatenate(tris)
    own = np.concatenate(owner)
    verts, t = _merge_vertices(xyz, t, MERGE_DISTANCE)
    a, b, c = verts[t[:, 0]], verts[t[:, 1]], verts[t[:, 2]]
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    # drop the triangles whose corners merged (a sphere's pole, the butterfly's collapsed
    # isoline) and exact zeros; thin slivers stay, or their neighbours would be left open
    keep = (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2]) & (area2 > 0)
    t, own = _repair_t_junctions(t[keep], own[keep], verts)
    return Mesh(verts, t, own, unmeshed)


def _repair_t_junctions(t: np.ndarray, own: np.ndarray, verts: np.ndarray):
    """BRepMesh leaves T-junctions next to the butterfly's collapsed isoline: a vertex lying
    on another triangle's edge, seen as a loop of three open edges through collinear points.
    The triangle holding the long edge is split at the middle vertex, which closes the mesh
    without adding any area. A loop of three open edges that is a true hole is filled with
    its triangle; anything larger is left open (and fails the watertightness tests)."""
    directed = t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = {(int(a), int(b)): k for k, (a, b) in enumerate(directed)}
    open_edges = [(a, b, k) for (a, b), k in key.items() if (b, a) not in key]
    if not open_edges:
        return t, own
    nxt: dict[int, list[tuple[int, int]]] = {}
    for a, b, k in open_edges:
        nxt.setdefault(b, []).append((a, k))  # the loop runs b -> a (against the face edge)
    t = t.copy()
    extra_t, extra_own = [], []
    used: set[int] = set()
    for a, b, k in open_edges:
        if k in used:
            continue
        for x, k2 in nxt.get(a, []):
            for y, k3 in nxt.get(x, []):
                if y != b or {k, k2, k3} & used:
                    continue
                used |= {k, k2, k3}
                pts = verts[[b, a, x]]
                if np.linalg.norm(np.cross(pts[1] - pts[0], pts[2] - pts[0])) > 1e-12:
                    extra_t.append((b, a, x))
                    extra_own.append(own[k // 3])
                    continue
                # collinear: the middle one of b, a, x lies on the edge between the other two
                axis = np.argmax(np.ptp(pts, axis=0))
                order = np.argsort(pts[:, axis])
                ids = np.array([b, a, x])
                lo, mid, hi = ids[order]
                # the open edge lo-hi (either direction) belongs to the triangle to split
                for p_, q_ in ((lo, hi), (hi, lo)):
                    kk = key.get((int(p_), int(q_)))
                    if kk is not None and (int(q_), int(p_)) not in key:
                        tri = kk // 3
                        r_ = int(sum(t[tri]) - p_ - q_)
                        t[tri] = (p_, mid, r_)
                        extra_t.append((mid, q_, r_))
                        extra_own.append(own[tri])
                        break
    if extra_t:
        t = np.vstack([t, np.asarray(extra_t, dtype=t.dtype)])
        own = np.concatenate([own, np.asarray(extra_own, dtype=own.dtype)])
    return t, own


MERGE_DISTANCE = 1e-9  # mm: nodes this close are one vertex (a collapsed isoline's nodes are
# evaluated at different parameters and agree only to round-off)


def _merge_vertices(xyz: np.ndarray, tris: np.ndarray, dist: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices within `dist` of each other merged (transitively); triangles re-indexed."""

    verts, inverse = np.unique(xyz, axis=0, return_inverse=True)
    pairs = cKDTree(verts).query_pairs(dist, output_type="ndarray")
    n = len(verts)
    if len(pairs):
        g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, label = connected_components(g, directed=False)
        first = np.full(label.max() + 1, -1)
        order = np.arange(n)
        first[label[::-1]] = order[::-1]  # the lowest index of each group represents it
        keep_idx, remap = np.unique(first[label], return_inverse=True)
        verts = verts[keep_idx]
        inverse = remap[inverse.reshape(-1)]
    return verts, inverse.reshape(-1)[tris]


def stl_bytes(m: Mesh) -> bytes:
    """Binary STL of a mesh (little-endian, 80-byte header)."""
    a, b, c = (m.vertices[m.triangles[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]  # slivers: a tiny normal
    rec = np.zeros(len(m.triangles), dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")]))
    rec["n"] = n
    rec["v"] = np.stack([a, b, c], axis=1)
    note = f", {len(m.unmeshed)} sliver faces not meshed" if m.unmeshed else ""
    header = f"millcert binary STL, units mm{note}".encode()[:80].ljust(80, b" ")
    return header + np.uint32(len(rec)).tobytes() + rec.tobytes()


def write_stl(part: TestPart, path: str | os.PathLike, tolerance: float = 0.01, angle_deg: float = 5.0) -> Mesh:
    m = mesh(part, tolerance, angle_deg)
    Path(path).write_bytes(stl_bytes(m))
    return m


# ---------------------------------------------------------------------------- feature map


def face_sample(face: TopoDS_Face, m: Mesh | None = None, face_idx: int | None = None):
    """A point inside the face and the outward normal there.

    The point is the centroid of the face's largest mesh triangle, projected on the surface,
    so it lies inside the trimmed face even when the face has holes.
    """
    surf = BRep_Tool.Surface_s(face)
    if m is not None and face_idx is not None:
        sel = m.triangles[m.face_index == face_idx]
        a, b, c = (m.vertices[sel[:, k]] for k in range(3))
        big = int(np.argmax(np.linalg.norm(np.cross(b - a, c - a), axis=1)))
        guess = (a[big] + b[big] + c[big]) / 3
        proj = GeomAPI_ProjectPointOnSurf(occ.pnt(guess), surf)
        u, v = proj.LowerDistanceParameters()
    else:
        u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
        u, v = (u0 + u1) / 2, (v0 + v1) / 2
    p = surf.Value(u, v)
    return (p.X(), p.Y(), p.Z()), occ.outward_normal(face, u, v)


def feature_map(part: TestPart, m: Mesh | None = None) -> dict:
    """Features and faces with labels, areas, a sample point and an outward normal per face."""
    if m is None:
        m = mesh(part, 0.05, 10.0)
    faces = []
    for i, (face, lab) in enumerate(zip(part.faces, part.labels, strict=True)):
        point, normal = face_sample(face, m, i)
        faces.append(
            {
                "id": lab.id,
                "feature": lab.feature,
                "role": lab.role,
                "kind": lab.kind,
                "defect_type": lab.defect_type,
                "area": occ.area(face),
                "sample_point": [round(c, 9) for c in point],
                "normal": [round(c, 12) for c in normal],
            }
        )
    features = [
        {
            "id": f.id,
            "defect_type": f.defect_type,
            "description": f.description,
            "faces": [lab.id for lab in part.labels if lab.feature == f.id],
        }
        for f in part.features
    ]

    box = Bnd_Box()
    BRepBndLib.AddOptimal_s(part.shape, box, False, False)
    xmin, ymin, zmin, xmax, ymax, zmax = box.Get()
    return {
        "parameters": {"tool_radius": part.params.tool_radius},
        "units": "mm",
        "solid": part.is_solid,
        "bounding_box": {"min": [xmin, ymin, zmin], "max": [xmax, ymax, zmax]},
        "volume": occ.volume(part.shape) if part.is_solid else None,
        "features": features,
        "faces": faces,
    }
