"""The paper's validation experiment (§5, fig. 10) redone: both reference techniques on the
test part, checked, and each out-of-band point explained.

An out-of-band point is put in one of three classes:
- `unreachable`: the checking means already says the tool cannot get there;
- `concave`: an excess at a concave place tighter than the ball: within R + s/2 of a
  concave edge of the part (radius 0: a wall's foot, a pocket's corner; s the flat
  step-over — the passes are blocked within R of a wall, so the next one may leave a
  scallop up to s/2 farther) or on a concave face of radius below R (the small groove, the
  narrow end of the evolving groove): material left there belongs to the part and the
  tool, not to the toolpath;
- `toolpath`: anything else — the toolpath's own error, and every gouge (no place excuses
  a tool that entered the part).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve
from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf
from OCP.gp import gp_Pnt
from OCP.TopAbs import TopAbs_EDGE
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS
from OCP.TopTools import TopTools_IndexedMapOfShape
from scipy.spatial import cKDTree

from cad.kinds import CONE, CYLINDER, SPHERE, TORUS
from cad.occ import outward_normal
from service.check.params import Band, CheckParams
from service.check.run import CheckResult, run_check
from service.check.statuses import EXCESS, GOUGE, UNREACHABLE
from service.geometry.nominal import NominalPart
from service.toolpath.generate.files import generate
from service.toolpath.generate.params import GenerateParams, flat_step_over

EDGE_STEP = 0.05  # mm: sampling of the concave edges
CLASSES = ("unreachable", "concave", "toolpath")


def concave_edge_points(part: NominalPart, step: float = EDGE_STEP) -> np.ndarray:
    """Points every `step` along the part's concave edges. An edge is concave where a point
    a little off it along n1 - n2 (n1, n2 the outward normals of its faces) is inside."""

    fs = part.projector.fs
    emap = TopTools_IndexedMapOfShape()  # in describe's order: edge i is fs.edge_* [i]
    for face in part.projector.faces:
        exp = TopExp_Explorer(face, TopAbs_EDGE)
        while exp.More():
            emap.Add(exp.Current())
            exp.Next()
    out = []
    for ei in range(emap.Extent()):
        f1, f2 = fs.edge_faces[ei]
        if f1 < 0 or f2 < 0:
            continue
        c = BRepAdaptor_Curve(TopoDS.Edge_s(emap.FindKey(ei + 1)))
        t0, t1 = c.FirstParameter(), c.LastParameter()
        p0, p1 = c.Value(t0), c.Value(t1)
        length = max(p0.Distance(p1), 1e-9)
        if c.GetType().name != "GeomAbs_Line":
            length = max(
                length,
                sum(
                    c.Value(t0 + (t1 - t0) * k / 16).Distance(c.Value(t0 + (t1 - t0) * (k + 1) / 16)) for k in range(16)
                ),
            )
        n = max(2, int(math.ceil(length / step)) + 1)
        pts = np.array([[c.Value(t).X(), c.Value(t).Y(), c.Value(t).Z()] for t in np.linspace(t0, t1, n)])
        mid = pts[n // 2]
        d = _normal(part, f1, mid) - _normal(part, f2, mid)
        if np.linalg.norm(d) < 1e-6:
            continue  # tangent faces: no corner
        probe = mid + 1e-3 * d / np.linalg.norm(d)
        if part.projector.project(probe[None]).e[0] < 0:
            out.append(pts)
    return np.vstack(out) if out else np.zeros((0, 3))


def _normal(part: NominalPart, f: int, p: np.ndarray) -> np.ndarray:

    face = part.projector.faces[f]
    proj = GeomAPI_ProjectPointOnSurf(gp_Pnt(*map(float, p)), BRep_Tool.Surface_s(face))
    u, v = proj.LowerDistanceParameters()
    return np.asarray(outward_normal(face, u, v))


def concave_radius(part: NominalPart, face: np.ndarray, P: np.ndarray) -> np.ndarray:
    """(k,) the concave radius of curvature of each face at its point P (inf where the face
    is not concave there): cylinders, spheres and tori turned inwards, cones by their local
    radius."""
    fs = part.projector.fs
    out = np.full(len(face), np.inf)
    for i, (f, p) in enumerate(zip(face, P, strict=True)):
        if f < 0 or fs.sgn[f] > 0:
            continue
        k = fs.kind[f]
        if k in (CYLINDER, SPHERE):
            out[i] = fs.prm[f, 0]
        elif k == TORUS:
            out[i] = fs.prm[f, 1]
        elif k == CONE:
            o, Z = fs.frame[f, 0], fs.frame[f, 3]
            w = p - o
            rho = np.linalg.norm(w - np.dot(w, Z) * Z)
            out[i] = rho / math.cos(fs.prm[f, 1])
    return out


@dataclass
class Explained:
    result: CheckResult
    classes: np.ndarray  # (k,) -1 in band or not evaluated, else an index into CLASSES
    summary: dict


def explain(
    part: NominalPart,
    res: CheckResult,
    scallop: float = 0.01,
    edges: np.ndarray | None = None,
    step_over: float | None = None,
) -> Explained:
    """Classify every out-of-band point (see the module docstring); per feature, the counts
    of each class, the gouges on concave faces of radius below R (the offset of such a face
    crosses itself: the ball enters the opposite side), the worst gouge and excess.
    step_over: the flat one of the path's tool (default the ball's for the scallop)."""
    R = res.params.tool_radius
    reach = R + (step_over if step_over is not None else flat_step_over(R, scallop)) / 2
    edges = concave_edge_points(part) if edges is None else edges
    jj, ii = res.ij[:, 0], res.ij[:, 1]
    M = np.column_stack([res.xs[ii], res.ys[jj], res.z_machined[jj, ii]])
    cls = np.full(len(res.e), -1, np.int64)
    cls[res.status == UNREACHABLE] = 0
    out = np.nonzero((res.status == EXCESS) | (res.status == GOUGE))[0]
    tight = np.zeros(len(res.e), bool)  # on a concave face of radius below R
    if len(out):
        proj = part.projector.project(M[out])
        near_edge = (
            cKDTree(edges).query(M[out], distance_upper_bound=reach * (1 + 1e-9))[0] <= reach
            if len(edges)
            else np.zeros(len(out), bool)
        )
        tight[out] = concave_radius(part, proj.face, proj.P) < R
        cls[out] = np.where((near_edge | tight[out]) & (res.status[out] == EXCESS), 1, 2)
    feats: dict[str, dict] = {}
    for k in np.nonzero(cls >= 0)[0]:
        f = res.face[k]
        fid = part.face_features[f] if f >= 0 else "?"
        d = feats.setdefault(
            fid, {c: 0 for c in CLASSES} | {"tight_gouges": 0, "worst_gouge": 0.0, "worst_excess": 0.0}
        )
        d[CLASSES[cls[k]]] += 1
        if res.status[k] == GOUGE:
            d["worst_gouge"] = min(d["worst_gouge"], float(res.e[k]))
            d["tight_gouges"] += int(tight[k])
        elif res.status[k] == EXCESS:
            d["worst_excess"] = max(d["worst_excess"], float(res.e[k]))
    return Explained(res, cls, feats)


BULL_CORNER = 2.0  # mm: the bull-nose of the experiment's third run (D = 2R, r = 2)


def experiment(
    part: NominalPart,
    tool_radius: float = 5.0,
    chordal: float = 0.01,
    scallop: float = 0.01,
    grid_step: float = 0.2,
    runs: tuple[str, ...] = ("a", "b"),
) -> dict:
    """The techniques at the given Mt and hc, checked on the whole part: "a" and "b" with
    the ball, "a-bull" technique a with a bull-nose end of the same radius (corner
    BULL_CORNER); per run the toolpath, the check result and the explanation."""
    edges = concave_edge_points(part)
    out = {}
    for run in runs:
        tech, _, tool = run.partition("-")
        bull = tool == "bull"
        path = generate(
            part,
            GenerateParams(
                technique="a" if tech == "a" else "b", tool_radius=tool_radius, chordal=chordal, scallop=scallop,
                reference="center", tool_shape="bull" if bull else "ball", corner_radius=BULL_CORNER if bull else 0.0,
            ),
        )  # fmt: skip
        res = run_check(
            path, CheckParams(tool_radius, grid_step=grid_step, band=Band.from_params(chordal, scallop)), part
        )
        step = flat_step_over(tool_radius, scallop, BULL_CORNER if bull else None)
        out[run] = {"path": path, "explained": explain(part, res, scallop, edges, step)}
    return out
