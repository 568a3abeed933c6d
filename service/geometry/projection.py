"""Exact projection of points onto a solid's faces: signed distance, nearest point and face.

`Projector(faces, shape).project(points)` is the fast path (numba kernels on the exact face
descriptions; the few points the kernel flags are finished by OpenCascade). `project_reference` is
its slow, obviously correct twin: OpenCascade's BRepExtrema_DistShapeShape per face and
BRepClass3d_SolidClassifier for the sign. Sign convention: e > 0 outside the solid (excess of
material when the point is a machined point), e < 0 inside (gouge).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import parallel_chunksize
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
from OCP.BRepClass3d import BRepClass3d_SolidClassifier
from OCP.BRepExtrema import BRepExtrema_DistShapeShape, BRepExtrema_SupportType
from OCP.BRepGProp import BRepGProp_Face
from OCP.gp import gp_Pnt, gp_Vec
from OCP.TopAbs import TopAbs_IN, TopAbs_ON
from OCP.TopoDS import TopoDS_Face, TopoDS_Shape

from cad.faces import FaceSet, describe
from cad.kinds import EDGE, FACE, VERTEX
from service.geometry.grid import xy_index
from service.geometry.kernels.data import Trims, edges_of, nurbs_of, surfaces_of
from service.geometry.kernels.project import project_many
from service.geometry.kernels.trim import build_raster

MAX_RASTER_CELLS = 128
INDEX_CELL = 1.0  # mm: XY cell of the face index
INDEX_REACH = 4.0  # mm: a cell lists the faces within this of it; answers farther scan all faces
MAX_INDEX_CELLS = 1_000_000


@dataclass
class Projection:
    """Per point: e (n,) signed distance mm; P (n, 3) nearest point; n (n, 3) outward normal
    at P (pseudo-normal on an edge); face (n,) index into the faces; support (n,) cad.kinds
    FACE, EDGE or VERTEX; exact_by_occ (n,) bool: finished by OpenCascade."""

    e: np.ndarray
    P: np.ndarray
    n: np.ndarray
    face: np.ndarray
    support: np.ndarray
    exact_by_occ: np.ndarray


class Projector:
    def __init__(self, faces: list[TopoDS_Face], shape: TopoDS_Shape):
        self.faces = list(faces)
        self.shape = shape
        self.fs: FaceSet = describe(self.faces)
        fs = self.fs
        # what the kernels take (kernels.data), built once
        self.surf, self.edges, self.nurbs = surfaces_of(fs), edges_of(fs), nurbs_of(fs)
        self.trim = Trims(fs.seg, fs.band, *build_raster(fs.uv, fs.seg, fs.seg_start, fs.band, MAX_RASTER_CELLS))
        # the faces near each XY cell: a point then visits a handful of faces, not all
        self.index = xy_index(fs.box, INDEX_REACH, INDEX_REACH, INDEX_CELL, MAX_INDEX_CELLS, INDEX_REACH)
        self._classifier = BRepClass3d_SolidClassifier(shape)

    def project_kernel(self, points: np.ndarray):
        """The numba kernel alone: (e, P, n, face, support, flag)."""
        pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        # chunks of points handed to the threads one at a time: a B-spline face's point costs
        # ten times a plane's, and equal shares left one core idle a third of the time
        with parallel_chunksize(1):
            return project_many(pts, self.index, self.surf, self.trim, self.edges, self.nurbs)

    def project(self, points: np.ndarray) -> Projection:
        """points : (n, 3) float64, mm."""
        e, P, N, face, support, flag = self.project_kernel(points)
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        redo = np.nonzero(flag)[0]
        occ_done = np.zeros(len(e), bool)
        if len(redo):
            slow = project_reference(self.faces, self.shape, pts[redo], self.fs.box, self._classifier)
            e[redo], P[redo], N[redo], face[redo], support[redo] = slow.e, slow.P, slow.n, slow.face, slow.support
            occ_done[redo] = True
        return Projection(e, P, N, face, support, occ_done)


_SUPPORT = {
    BRepExtrema_SupportType.BRepExtrema_IsInFace: FACE,
    BRepExtrema_SupportType.BRepExtrema_IsOnEdge: EDGE,
    BRepExtrema_SupportType.BRepExtrema_IsVertex: VERTEX,
}


def project_reference(
    faces: list[TopoDS_Face],
    shape: TopoDS_Shape,
    points: np.ndarray,
    boxes: np.ndarray | None = None,
    classifier: BRepClass3d_SolidClassifier | None = None,
) -> Projection:
    """The slow twin: for each point, OpenCascade's distance to each face whose bounding box
    could hold a nearer point (boxes visited nearest first). The sign: where OCC's nearest
    point is inside a face, from OCC's own outward normal there (BRepGProp_Face); on an edge
    or a vertex, from BRepClass3d_SolidClassifier. (The classifier alone is not reliable: it
    calls points inside the smooth feature, under its ruled B-spline face, outside.)"""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if boxes is None:
        boxes = describe(faces).box
    if classifier is None:
        classifier = BRepClass3d_SolidClassifier(shape)
    n = len(pts)
    out = Projection(
        np.empty(n), np.empty((n, 3)), np.zeros((n, 3)), np.empty(n, np.int64), np.empty(n, np.int8), np.ones(n, bool)
    )
    lo, hi = boxes[:, :3], boxes[:, 3:]
    for i, q in enumerate(pts):
        lb = (np.maximum(0, np.maximum(lo - q, q - hi)) ** 2).sum(axis=1)
        v = BRepBuilderAPI_MakeVertex(gp_Pnt(*q)).Vertex()
        best, best_f, best_p, best_s = np.inf, -1, None, FACE
        for f in np.argsort(lb, kind="stable"):
            if lb[f] > best * best:
                break
            dss = BRepExtrema_DistShapeShape(v, faces[f])
            if not dss.IsDone():
                raise RuntimeError(f"BRepExtrema_DistShapeShape failed for face {f}")
            d = dss.Value()
            if d < best:
                p = dss.PointOnShape2(1)
                best, best_f, best_p = d, int(f), (p.X(), p.Y(), p.Z())
                best_s = _SUPPORT.get(dss.SupportTypeShape2(1), FACE)
                best_uv = dss.ParOnFaceS2(1) if best_s == FACE else None
        sign = None
        if best_s == FACE and best > 1e-9:
            pp, nv = gp_Pnt(), gp_Vec()
            assert best_uv is not None  # found with the face support
            BRepGProp_Face(faces[best_f]).Normal(best_uv[0], best_uv[1], pp, nv)
            proj = float(np.dot(q - np.asarray(best_p), (nv.X(), nv.Y(), nv.Z())))
            if abs(proj) > 1e-6 * best * nv.Magnitude():
                sign = 1.0 if proj > 0 else -1.0
        if sign is None:
            classifier.Perform(gp_Pnt(*q), 1e-9)
            state = classifier.State()
            sign = -1.0 if state == TopAbs_IN else (0.0 if state == TopAbs_ON else 1.0)
        out.e[i] = sign * best if sign != 0 else 0.0
        out.P[i] = best_p
        out.face[i] = best_f
        out.support[i] = best_s
        d = q - np.asarray(best_p)
        L = np.linalg.norm(d)
        if L > 0:
            out.n[i] = d / L * (1.0 if sign >= 0 else -1.0)
    return out
