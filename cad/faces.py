"""The exact faces of a shape as plain numeric descriptions for the numeric kernels.

`describe(faces)` reads each face once: its surface (plane, cylinder, cone, sphere, torus
with their frames and radii in OpenCascade's own parametrisation; any other surface as a
NURBS: degrees, knots, poles, weights), the sign that turns the surface's natural normal
(Su x Sv) into the outward normal of the solid, its trimming as UV segments, and its boundary
edges (lines and circles exactly, others as NURBS curves). Everything is a numpy array so
that numba kernels can take it; nothing is approximated by a mesh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from OCP.Bnd import Bnd_Box
from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Curve2d, BRepAdaptor_Surface
from OCP.BRepBndLib import BRepBndLib
from OCP.BRepTools import BRepTools, BRepTools_WireExplorer
from OCP.Geom import Geom_BSplineSurface, Geom_RectangularTrimmedSurface, Geom_TrimmedCurve
from OCP.GeomAbs import GeomAbs_CurveType, GeomAbs_SurfaceType
from OCP.GeomConvert import GeomConvert
from OCP.gp import gp_Pnt, gp_Vec
from OCP.Standard import Standard_DomainError
from OCP.TopAbs import TopAbs_EDGE, TopAbs_REVERSED, TopAbs_VERTEX, TopAbs_WIRE
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopoDS import TopoDS, TopoDS_Face
from OCP.TopTools import TopTools_IndexedMapOfShape

from cad.errors import CadError
from cad.kinds import CONE, CYLINDER, E_CIRCLE, E_LINE, E_NURBS, NURBS, PLANE, SPHERE, TORUS
from cad.occ import outward_normal

UV_SAMPLES_PER_CURVE = 512  # pcurve sampling of non-straight trimming curves (in-face test)
NURBS_SEEDS = 24  # seed grid per direction for Newton on NURBS surfaces

_KINDS = {
    GeomAbs_SurfaceType.GeomAbs_Plane: PLANE,
    GeomAbs_SurfaceType.GeomAbs_Cylinder: CYLINDER,
    GeomAbs_SurfaceType.GeomAbs_Cone: CONE,
    GeomAbs_SurfaceType.GeomAbs_Sphere: SPHERE,
    GeomAbs_SurfaceType.GeomAbs_Torus: TORUS,
}


@dataclass
class FaceSet:
    """Numeric description of F faces, E edges (arrays; see the module docstring).

    kind : (F,) int64 — PLANE..NURBS
    frame : (F, 4, 3) float64 — origin, X, Y, Z of the surface's gp_Ax3 (unused for NURBS)
    prm : (F, 2) float64 — cylinder/sphere (r, 0), cone (ref radius, semi-angle), torus (R, r)
    sgn : (F,) float64 — outward normal = sgn * (Su x Sv)/|Su x Sv|
    box : (F, 6) float64 — axis-aligned bounds, mm
    uv : (F, 4) float64 — umin, umax, vmin, vmax of the face; uper/vper: (F,) periods or 0
    seg, seg_start : (S, 5) UV trimming segments (u0, v0, u1, v1, sampled), (F+1,) offsets
    edge_kind, edge_geo, edge_faces, face_edges, face_edge_start: the boundary edges
    nurbs_*: packed NURBS surfaces and curves
    """

    kind: np.ndarray
    frame: np.ndarray
    prm: np.ndarray
    sgn: np.ndarray
    box: np.ndarray
    uv: np.ndarray
    uper: np.ndarray
    vper: np.ndarray
    seg: np.ndarray
    seg_start: np.ndarray
    band: np.ndarray  # (F,) UV distance within which the sampled trimming may disagree with the exact one
    edge_kind: np.ndarray
    edge_geo: np.ndarray  # (E, 15): line p0 p1 | circle c X Y Z r t0 t1 | nurbs curve id, t0, t1
    edge_faces: np.ndarray  # (E, 2)
    edge_box: np.ndarray  # (E, 6)
    edge_verts: np.ndarray  # (E, 2) first and last vertex of each edge
    vert_xyz: np.ndarray  # (V, 3)
    vert_pn: np.ndarray  # (V, 3) angle-weighted pseudo-normal, 0 where undefined (apex, pole)
    face_edges: np.ndarray
    face_edge_start: np.ndarray
    surf_id: np.ndarray  # (F,) index of the NURBS surface or -1
    ns_int: np.ndarray  # (NS, 8) deg_u, deg_v, n_u, n_v, knot_u_start, knot_v_start, pole_start, rational
    ns_knots: np.ndarray
    ns_poles: np.ndarray  # (P, 4) x, y, z, w
    ns_seed: np.ndarray  # (NS, NURBS_SEEDS**2, 5) u, v, x, y, z
    nc_int: np.ndarray  # (NC, 5) degree, n_poles, knot_start, pole_start, rational
    nc_knots: np.ndarray
    nc_poles: np.ndarray
    faces: list  # the TopoDS faces, in order

    @property
    def n_faces(self) -> int:
        return len(self.kind)


def _xyz(p) -> list[float]:
    return [p.X(), p.Y(), p.Z()]


def _ax3(ax) -> tuple[list[float], ...]:
    return _xyz(ax.Location()), _xyz(ax.XDirection()), _xyz(ax.YDirection()), _xyz(ax.Direction())


def _natural_normal_sign(face: TopoDS_Face, kind: int, frame) -> float:
    """+1/-1: the outward normal = sign * (Su x Sv) in our own formulas for the kind."""
    s = -1.0 if face.Orientation() == TopAbs_REVERSED else 1.0
    if kind == NURBS:
        return s
    # our formulas use X, Y, Z as given; (X x Y) . Z tells a left-handed (indirect) frame,
    # which flips Su x Sv relative to the right-handed formulas
    _, x, y, z = (np.asarray(v) for v in frame)
    return s * float(np.sign(np.dot(np.cross(x, y), z)))


def bspline_surface(face: TopoDS_Face) -> Geom_BSplineSurface:
    """The face's surface as a B-spline, in the same parameters (its pcurves stay true): a
    B-spline as it is; a Bézier, a surface of revolution or of extrusion of a B-spline curve
    converted exactly; one unbounded in a direction (an extrusion, an offset of a plane)
    first trimmed to the face's parameter range."""
    surf = BRep_Tool.Surface_s(face)
    if not isinstance(surf, Geom_BSplineSurface):
        try:
            surf = GeomConvert.SurfaceToBSplineSurface_s(surf)
        except Standard_DomainError:  # infinite: the face's own range of it
            u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
            surf = GeomConvert.SurfaceToBSplineSurface_s(Geom_RectangularTrimmedSurface(surf, u0, u1, v0, v1))
    if surf.IsUPeriodic() or surf.IsVPeriodic():
        # the kernels read clamped knot vectors: a periodic one (a revolution's) made clamped,
        # the same surface in the same parameters
        surf = surf.Copy()  # (OCP hands back the B-spline itself)
        if surf.IsUPeriodic():
            surf.SetUNotPeriodic()
        if surf.IsVPeriodic():
            surf.SetVNotPeriodic()
    return surf


def _uv_segments(face: TopoDS_Face) -> tuple[list[tuple[float, float, float, float, float]], float]:
    """The face's trimming loops in UV as straight segments (pcurves sampled), and the
    largest distance between a sampled pcurve and its chords (the in-face test's band)."""
    segs = []
    sag = 0.0
    wexp = TopExp_Explorer(face, TopAbs_WIRE)
    while wexp.More():
        wire = TopoDS.Wire_s(wexp.Current())
        exp = BRepTools_WireExplorer(wire, face)
        while exp.More():
            edge = exp.Current()
            c2 = BRepAdaptor_Curve2d(edge, face)
            t0, t1 = c2.FirstParameter(), c2.LastParameter()
            n = 1 if c2.GetType() == GeomAbs_CurveType.GeomAbs_Line else UV_SAMPLES_PER_CURVE
            ts = np.linspace(t0, t1, n + 1)
            if edge.Orientation() == TopAbs_REVERSED:
                ts = ts[::-1]
            pts = [c2.Value(float(t)) for t in ts]
            for p, q in pairwise(pts):
                segs.append((p.X(), p.Y(), q.X(), q.Y(), 0.0 if n == 1 else 1.0))
            if n > 1:
                for k in range(n):
                    m = c2.Value(float((ts[k] + ts[k + 1]) / 2))
                    sag = max(sag, _point_segment_distance(m.X(), m.Y(), *segs[-n + k][:4]))
            exp.Next()
        wexp.Next()
    return segs, sag


def _point_segment_distance(px, py, ax, ay, bx, by) -> float:
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / L2))
    return math.hypot(ax + t * dx - px, ay + t * dy - py)


def describe(faces: list[TopoDS_Face]) -> FaceSet:
    F = len(faces)
    kind = np.zeros(F, np.int64)
    frame = np.zeros((F, 4, 3))
    prm = np.zeros((F, 2))
    sgn = np.zeros(F)
    box = np.zeros((F, 6))
    uv = np.zeros((F, 4))
    uper = np.zeros(F)
    vper = np.zeros(F)
    band = np.zeros(F)
    seg_list, seg_start = [], [0]
    surf_id = np.full(F, -1, np.int64)
    ns_int: list[list[int]] = []
    ns_knots: list[float] = []
    ns_poles: list[list[float]] = []
    ns_seed: list[list[list[float]]] = []
    for i, face in enumerate(faces):
        ad = BRepAdaptor_Surface(face, True)
        k = _KINDS.get(ad.GetType(), NURBS)
        kind[i] = k
        if k == PLANE:
            frame[i] = _ax3(ad.Plane().Position())
        elif k == CYLINDER:
            c = ad.Cylinder()
            frame[i], prm[i] = _ax3(c.Position()), (c.Radius(), 0)
        elif k == CONE:
            c = ad.Cone()
            frame[i], prm[i] = _ax3(c.Position()), (c.RefRadius(), c.SemiAngle())
        elif k == SPHERE:
            c = ad.Sphere()
            frame[i], prm[i] = _ax3(c.Position()), (c.Radius(), 0)
        elif k == TORUS:
            c = ad.Torus()
            frame[i], prm[i] = _ax3(c.Position()), (c.MajorRadius(), c.MinorRadius())
        else:
            surf_id[i] = len(ns_int)
            pack_surface(bspline_surface(face), face, ns_int, ns_knots, ns_poles, ns_seed)
        sgn[i] = _natural_normal_sign(face, k, frame[i])
        b = Bnd_Box()
        BRepBndLib.AddOptimal_s(face, b, False, False)
        box[i] = b.Get()
        uv[i] = BRepTools.UVBounds_s(face)
        uper[i] = ad.UPeriod() if ad.IsUPeriodic() else 0.0
        vper[i] = ad.VPeriod() if ad.IsVPeriodic() else 0.0
        s, sag = _uv_segments(face)
        band[i] = 2 * sag + 1e-9
        # column 4: 1 for a chord of a sampled curve (the in-face answer near it is uncertain
        # within the band), 0 for an exact straight trimming segment
        seg_list.extend(s)
        seg_start.append(len(seg_list))
    return FaceSet(
        kind=kind,
        frame=frame,
        prm=prm,
        sgn=sgn,
        box=box,
        uv=uv,
        uper=uper,
        vper=vper,
        seg=np.asarray(seg_list, np.float64).reshape(-1, 5),
        seg_start=np.asarray(seg_start, np.int64),
        band=band,
        surf_id=surf_id,
        ns_int=np.asarray(ns_int, np.int64).reshape(-1, 8),
        ns_knots=np.asarray(ns_knots, np.float64),
        ns_poles=np.asarray(ns_poles, np.float64).reshape(-1, 4),
        ns_seed=np.asarray(ns_seed, np.float64).reshape(-1, NURBS_SEEDS * NURBS_SEEDS, 5),
        faces=list(faces),
        **_edges(faces),
    )


def pack_surface(s: Geom_BSplineSurface, face, ns_int, ns_knots, ns_poles, ns_seed) -> None:
    nu, nv = s.NbUPoles(), s.NbVPoles()
    ku = [s.UKnotSequence().Value(j) for j in range(1, s.UKnotSequence().Length() + 1)]
    kv = [s.VKnotSequence().Value(j) for j in range(1, s.VKnotSequence().Length() + 1)]
    rational = s.IsURational() or s.IsVRational()
    ns_int.append(
        [s.UDegree(), s.VDegree(), nu, nv, len(ns_knots), len(ns_knots) + len(ku), len(ns_poles), int(rational)]
    )
    ns_knots.extend(ku)
    ns_knots.extend(kv)
    for a in range(1, nu + 1):
        for b in range(1, nv + 1):
            p = s.Pole(a, b)
            ns_poles.append([p.X(), p.Y(), p.Z(), s.Weight(a, b)])
    u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
    seeds = []
    for u in np.linspace(u0, u1, NURBS_SEEDS):
        for v in np.linspace(v0, v1, NURBS_SEEDS):
            p = s.Value(float(u), float(v))
            seeds.append([u, v, p.X(), p.Y(), p.Z()])
    ns_seed.append(seeds)


def _edges(faces: list[TopoDS_Face]):
    """Unique edges of the faces with their geometry and the (up to two) faces they bound."""
    emap = TopTools_IndexedMapOfShape()
    face_edges, face_edge_start = [], [0]
    owners: dict[int, list[int]] = {}
    for fi, face in enumerate(faces):
        exp = TopExp_Explorer(face, TopAbs_EDGE)
        seen = set()
        while exp.More():
            e = exp.Current()
            idx = emap.Add(e) - 1
            if idx not in seen:
                seen.add(idx)
                face_edges.append(idx)
                owners.setdefault(idx, []).append(fi)
            exp.Next()
        face_edge_start.append(len(face_edges))
    E = emap.Extent()
    edge_kind = np.zeros(E, np.int64)
    edge_geo = np.zeros((E, 15))
    edge_faces = np.full((E, 2), -1, np.int64)
    edge_box = np.zeros((E, 6))
    nc_int: list[list[int]] = []
    nc_knots: list[float] = []
    nc_poles: list[list[float]] = []
    for ei in range(E):
        edge = TopoDS.Edge_s(emap.FindKey(ei + 1))
        fs = owners.get(ei, [])
        edge_faces[ei, : min(2, len(fs))] = fs[:2]
        b = Bnd_Box()
        BRepBndLib.AddOptimal_s(edge, b, False, False)
        edge_box[ei] = b.Get()
        if BRep_Tool.Degenerated_s(edge):
            p = BRep_Tool.Pnt_s(TopExp.FirstVertex_s(edge))
            edge_kind[ei] = E_LINE
            edge_geo[ei, :6] = _xyz(p) + _xyz(p)
            continue
        c = BRepAdaptor_Curve(edge)
        t0, t1 = c.FirstParameter(), c.LastParameter()
        typ = c.GetType()
        if typ == GeomAbs_CurveType.GeomAbs_Line:
            edge_kind[ei] = E_LINE
            edge_geo[ei, :6] = _xyz(c.Value(t0)) + _xyz(c.Value(t1))
        elif typ == GeomAbs_CurveType.GeomAbs_Circle:
            circ = c.Circle()
            ax = circ.Position()
            edge_kind[ei] = E_CIRCLE
            edge_geo[ei, :12] = (
                _xyz(ax.Location()) + _xyz(ax.XDirection()) + _xyz(ax.YDirection()) + _xyz(ax.Direction())
            )
            edge_geo[ei, 12:15] = circ.Radius(), t0, t1
        else:
            curve = BRep_Tool.Curve_s(edge, 0.0, 1.0)
            bs = GeomConvert.CurveToBSplineCurve_s(Geom_TrimmedCurve(curve, t0, t1))
            edge_kind[ei] = E_NURBS
            edge_geo[ei, 0] = len(nc_int)
            edge_geo[ei, 1] = bs.FirstParameter()
            edge_geo[ei, 2] = bs.LastParameter()
            knots = [bs.KnotSequence().Value(j) for j in range(1, bs.KnotSequence().Length() + 1)]
            nc_int.append([bs.Degree(), bs.NbPoles(), len(nc_knots), len(nc_poles), int(bs.IsRational())])
            nc_knots.extend(knots)
            for j in range(1, bs.NbPoles() + 1):
                p = bs.Pole(j)
                nc_poles.append([p.X(), p.Y(), p.Z(), bs.Weight(j)])
    return dict(
        edge_kind=edge_kind,
        edge_geo=edge_geo,
        edge_faces=edge_faces,
        edge_box=edge_box,
        face_edges=np.asarray(face_edges, np.int64),
        face_edge_start=np.asarray(face_edge_start, np.int64),
        **_vertex_pseudo_normals(faces, emap),
        nc_int=np.asarray(nc_int, np.int64).reshape(-1, 5),
        nc_knots=np.asarray(nc_knots, np.float64),
        nc_poles=np.asarray(nc_poles, np.float64).reshape(-1, 4),
    )


def _vertex_pseudo_normals(faces: list[TopoDS_Face], emap: TopTools_IndexedMapOfShape) -> dict:
    """Angle-weighted pseudo-normals at vertices (Baerentzen & Aanaes 2005): the sum over the
    face corners at a vertex of corner angle x outward face normal. The sign of
    (Q - V) . N tells inside from outside when V is Q's nearest point."""

    vmap = TopTools_IndexedMapOfShape()
    for face in faces:
        TopExp.MapShapes_s(face, TopAbs_VERTEX, vmap)
    V = vmap.Extent()
    xyz = np.array([_xyz(BRep_Tool.Pnt_s(TopoDS.Vertex_s(vmap.FindKey(i + 1)))) for i in range(V)]).reshape(-1, 3)
    pn = np.zeros((V, 3))
    bad = np.zeros(V, bool)
    E = emap.Extent()
    edge_verts = np.zeros((E, 2), np.int64)
    for ei in range(E):
        e = TopoDS.Edge_s(emap.FindKey(ei + 1))
        edge_verts[ei] = vmap.FindIndex(TopExp.FirstVertex_s(e)) - 1, vmap.FindIndex(TopExp.LastVertex_s(e)) - 1

    def tangent(edge, at_start: bool):
        """Unit tangent of the edge at one end, pointing into the edge, as the wire runs."""
        c = BRepAdaptor_Curve(edge)
        forward = edge.Orientation() != TopAbs_REVERSED
        t = c.FirstParameter() if at_start == forward else c.LastParameter()
        p, d = gp_Pnt(), gp_Vec()
        c.D1(t, p, d)
        v = np.array([d.X(), d.Y(), d.Z()])
        if not forward:
            v = -v
        if not at_start:
            v = -v
        L = np.linalg.norm(v)
        return v / L if L > 1e-12 else None

    for face in faces:
        wexp = TopExp_Explorer(face, TopAbs_WIRE)
        while wexp.More():
            wire = TopoDS.Wire_s(wexp.Current())
            edges = []
            exp = BRepTools_WireExplorer(wire, face)
            while exp.More():
                edges.append(exp.Current())
                exp.Next()
            for k, e_in in enumerate(edges):
                e_out = edges[(k + 1) % len(edges)]
                vx = TopExp.LastVertex_s(e_in, True)
                vi = vmap.FindIndex(vx) - 1
                if BRep_Tool.Degenerated_s(e_in) or BRep_Tool.Degenerated_s(e_out):
                    bad[vi] = True
                    continue
                t_in, t_out = tangent(e_in, False), tangent(e_out, True)
                if t_in is None or t_out is None:
                    bad[vi] = True
                    continue
                angle = math.acos(max(-1.0, min(1.0, float(np.dot(t_in, t_out)))))
                uvp = BRep_Tool.Parameters_s(vx, face)
                try:
                    n = np.asarray(outward_normal(face, uvp.X(), uvp.Y()))
                except CadError:
                    bad[vi] = True
                    continue
                pn[vi] += angle * n
            wexp.Next()
    L = np.linalg.norm(pn, axis=1)
    bad |= L < 1e-9
    pn[~bad] /= L[~bad, None]
    pn[bad] = 0.0
    return dict(edge_verts=edge_verts, vert_xyz=xyz, vert_pn=pn)
