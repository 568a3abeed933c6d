"""A CMM probe plan from the CL data (paper §4.2): measuring points chosen among the CL points
of the toolpath, each with its nominal point on the exact faces (the contact point of the
ball) and the measuring direction (the outward normal there); then every move of a vertical
stylus to it — straight down from the clearance height to the approach point, along −n to
the contact, back along n by the retract distance, up again — checked clear of the exact
solid. A point that cannot be reached that way is left out with its reason, never dropped.

Clearance is proved, not sampled: the distance to the solid is 1-Lipschitz, so a move is
walked by sphere tracing (each step as long as the distance left over the margin), and the
shaft is traced up its axis at positions h apart along a move, against margin + h/2.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from cad.kinds import FACE
from service.cmm.params import PlanParams
from service.errors import ParameterError
from service.geometry.kernels.cells import box_distance
from service.toolpath.model import Toolpath

if TYPE_CHECKING:  # annotations only: the API reads and writes plans without the B-rep kernel
    from service.geometry.nominal import NominalPart


@dataclass
class PlanPoint:
    label: str
    feature: str
    face: str
    P: tuple[float, float, float]  # nominal contact point on the exact face
    n: tuple[float, float, float]  # outward normal: the measuring direction is -n
    cl_index: int  # the CL point it was chosen from
    toolpath_line: int


@dataclass
class Plan:
    params: PlanParams
    points: list[PlanPoint]
    left_out: list[dict]  # {cl_index, toolpath_line, feature, face, P, n, reason}
    z_clear: float
    candidates: int
    info: dict = field(default_factory=dict)


THIN = 2  # candidates per spacing, along each axis: up to THIN³ in a cell of the spread
EXACT_WITHIN = 3.0  # mm: nearer than this to a face's box, the distance is the exact projection's


def distance(part: NominalPart, pts: np.ndarray) -> np.ndarray:
    """A lower bound of the distance of each point to the solid's boundary, exact (the
    projection onto the exact faces) within EXACT_WITHIN of a face's bounding box, the distance
    to the nearest box beyond. Unsigned: the moves it serves start outside and are walked or
    sampled finely enough to meet the boundary before they could pass it."""
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros(0)
    bound = box_distance(np.ascontiguousarray(pts), part.projector.fs.box)
    near = np.nonzero(bound < EXACT_WITHIN)[0]
    if len(near):
        bound[near] = np.abs(part.projector.project(pts[near]).e)
    return bound


def clear_paths(part: NominalPart, a: np.ndarray, b: np.ndarray, radius: float, margin: float) -> np.ndarray:
    """Whether a ball of `radius` moved from a[k] to b[k] stays farther than `margin` from the
    solid, for every k at once. Sphere tracing: at s, the distance d allows a step of
    d − radius − margin without contact; a slack below 1 µm counts as a contact, and a move
    not proved clear within the steps allowed is not clear."""
    k = len(a)
    ab = b - a
    length = np.linalg.norm(ab, axis=1)
    u = np.divide(ab, length[:, None], out=np.zeros_like(ab), where=length[:, None] > 0)
    s = np.zeros(k)
    clear = np.zeros(k, bool)
    active = np.ones(k, bool)
    need = radius + margin
    for _ in range(TRACE_STEPS):
        idx = np.nonzero(active)[0]
        if not len(idx):
            break
        slack = distance(part, a[idx] + s[idx, None] * u[idx]) - need
        hit = slack < 1e-3
        done = ~hit & (s[idx] >= length[idx])
        clear[idx[done]] = True
        active[idx[hit | done]] = False
        go = ~hit & ~done
        s[idx[go]] = np.minimum(length[idx[go]], s[idx[go]] + slack[go])
    return clear


TRACE_STEPS = 2000


def clear_shafts(part: NominalPart, a: np.ndarray, b: np.ndarray, p: PlanParams) -> np.ndarray:
    """Whether the shaft (a vertical segment from the top of the tip to the head) stays clear
    while the tip centre moves from a[k] to b[k]. The shaft is taken at positions h apart
    along the move; at each, a ball of the shaft's radius is traced up its axis (clear_paths)
    with margin + h/2: the distance being 1-Lipschitz, every position between is then clear."""
    if not len(a):
        return np.zeros(0, bool)
    h = SHAFT_STEP
    steps = max(1, math.ceil(float(np.max(np.linalg.norm(b - a, axis=1))) / h))
    t = np.linspace(0.0, 1.0, steps + 1)
    centres = (a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]).reshape(-1, 3)
    up = np.array([0.0, 0.0, 1.0])
    bottom = centres + (p.tip_diameter / 2) * up
    top = centres + p.stylus_length * up
    ok = clear_paths(part, bottom, top, p.shaft_diameter / 2, p.margin + h / 2)
    return np.asarray(ok.reshape(len(a), -1).all(axis=1))


SHAFT_STEP = 0.5  # mm between the shaft's positions checked along a move


def routes(P: np.ndarray, n: np.ndarray, z_clear: float, p: PlanParams) -> dict[str, np.ndarray]:
    """The tip centre's stations for each point (k, 3): above the approach, approach, contact,
    retract, above the retract."""
    r = p.tip_diameter / 2
    approach = P + (r + p.approach) * n
    retract = P + (r + p.retract) * n
    up = np.column_stack
    return {
        "above_approach": up([approach[:, 0], approach[:, 1], np.full(len(P), z_clear)]),
        "approach": approach,
        "contact": P + r * n,
        "retract": retract,
        "above_retract": up([retract[:, 0], retract[:, 1], np.full(len(P), z_clear)]),
    }


def route(point: np.ndarray, normal: np.ndarray, z_clear: float, p: PlanParams) -> dict[str, np.ndarray]:
    return {k: v[0] for k, v in routes(point[None, :], normal[None, :], z_clear, p).items()}


REASONS = {
    "down": "faces down: a vertical stylus cannot touch it from above",
    "descent": "the descent to the approach point meets the part (under an overhang, or a pocket tighter than the tip)",
    "approach": "the approach along the normal meets the part before the point (a groove narrower than the tip)",
    "touch": "the tip would touch another face first (a concave place tighter than the tip)",
    "retract": "the retract along the normal meets the part",
    "shaft": "the stylus shaft would touch the part (a wall near the point)",
    "rise": "the rise from the retract point meets the part",
}


def reachability(part: NominalPart, P: np.ndarray, n: np.ndarray, z_clear: float, p: PlanParams) -> list[str]:
    """Per point, '' when the stylus reaches it on the planned route, else the reason; each
    check only for the points that passed the ones before."""
    r = p.tip_diameter / 2
    reason = np.array([""] * len(P), dtype=object)
    st = routes(P, n, z_clear, p)

    def check(key: str, passed: np.ndarray) -> None:
        live = np.nonzero(reason == "")[0]
        fail = live[~passed[live]] if passed.shape == reason.shape else live[~passed]
        reason[fail] = REASONS[key]

    check("down", n[:, 2] >= -1e-6)
    for key, a, b, radius, margin in (
        ("descent", "above_approach", "approach", r, p.margin),
        ("approach", "approach", None, r, p.margin / 2),
    ):
        live = np.nonzero(reason == "")[0]
        end = st[b][live] if b else st["contact"][live] + p.margin * n[live]
        check(key, clear_paths(part, st[a][live], end, radius, margin))
    live = np.nonzero(reason == "")[0]
    touch = part.projector.project(st["contact"][live]) if len(live) else None
    if touch is not None:
        check("touch", (np.abs(touch.e - r) <= 1e-6) & (np.linalg.norm(touch.P - P[live], axis=1) <= 1e-4))
    if p.retract > p.approach:
        live = np.nonzero(reason == "")[0]
        check("retract", clear_paths(part, st["approach"][live], st["retract"][live], r, p.margin))
    for a, b in (("approach", "contact"), ("contact", "retract")):
        live = np.nonzero(reason == "")[0]
        check("shaft", clear_shafts(part, st[a][live], st[b][live], p))
    live = np.nonzero(reason == "")[0]
    check("rise", clear_paths(part, st["retract"][live], st["above_retract"][live], r, p.margin))
    return [str(x) for x in reason]


def candidates(part: NominalPart, path: Toolpath, tool_radius: float, p: PlanParams):
    """(cl_index, P, n, face) of the CL points whose tool is in contact with the part: a
    ball's centre at R from it; any other tool (flat, bull-nose) dropped over the point's
    axis stops at the point's height, on the point it touches."""
    from service.check.run import tip_points, tools_of

    tools, tool_of_point = tools_of(path, tool_radius)
    tips = tip_points(path, tools, tool_of_point)
    feed = np.nonzero(~path.rapid)[0]
    found = []
    for t_index, tool in enumerate(tools):
        mine = feed[tool_of_point[feed] == t_index]
        at = path.centers(tool.R)[mine] if tool.shape == "ball" else tips[mine]
        # thinned first: one CL point per cell of a THIN-th of the spacing (the plan's points
        # are spread by the spacing afterwards; the rest would be projected for nothing)
        _, keep = np.unique(np.floor(at / (p.spacing / THIN)).astype(np.int64), axis=0, return_index=True)
        keep = np.sort(keep)
        mine, at = mine[keep], at[keep]
        if tool.shape == "ball":
            e, P, n, face, support, flag = part.projector.project_kernel(at)
            near = np.abs(e - tool.R) <= p.contact_tolerance
        else:
            dropper = part.tool_dropper(tool)
            z, P, n, _ = dropper.contacts(at[:, 0], at[:, 1])  # z: the corner ball's centre, r over the tip
            near = np.abs(z - dropper.r - at[:, 2]) <= p.contact_tolerance
            P = np.where(np.isfinite(P), P, 0.0)
            e, _, n_face, face, support, flag = part.projector.project_kernel(P)
            # a contact of the face proper: its normal the face's (not the tool's own at an
            # edge it rests on — a point exactly on the edge may project onto either face)
            near &= np.isfinite(z) & (np.abs(e) <= 1e-6) & (np.einsum("ij,ij->i", n, n_face) >= 1 - 1e-9)
        # on a face proper: an edge's or a vertex's pseudo-normal is no measuring direction;
        # nor is a point the kernel flags (its nearest point near a trimming boundary, so near
        # an edge: OpenCascade would settle it, at 5 ms a point, for a point a CMM should not
        # take anyway)
        contact = near & (support == FACE) & (flag == 0)
        found.append((mine[contact], P[contact], n[contact], face[contact]))
    cl, P, n, face = (np.concatenate(col) for col in zip(*found, strict=True))
    order = np.argsort(cl, kind="stable")  # the toolpath's order, whatever the tools
    return cl[order], P[order], n[order], face[order]


def _spread(idx: np.ndarray, pts: np.ndarray, spacing: float) -> np.ndarray:
    """One point per spacing × spacing × spacing cell, the first met along the toolpath."""
    if not len(idx):
        return idx
    cells = np.floor(pts / spacing).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    return idx[np.sort(first)]


def select(part: NominalPart, path: Toolpath, tool_radius: float, p: PlanParams) -> tuple[np.ndarray, ...]:
    """Chosen rows of the candidates: spread by `spacing`, with the minimums per feature and
    per large face, at most `max_points`."""
    cl, P, n, face = candidates(part, path, tool_radius, p)
    order = np.arange(len(cl))
    chosen = set(_spread(order, P, p.spacing).tolist())
    feats = part.face_features[face] if len(face) else np.array([], str)
    for f in dict.fromkeys(feats.tolist()):
        have = [k for k in chosen if feats[k] == f]
        if len(have) < p.min_per_feature:
            pool = np.nonzero(feats == f)[0]
            extra = pool[np.linspace(0, len(pool) - 1, min(len(pool), p.min_per_feature)).astype(int)]
            chosen.update(extra.tolist())
    areas = face_areas(part)
    for fi in np.unique(face):
        if areas[fi] >= p.min_face_area and not any(face[k] == fi for k in chosen):
            chosen.add(int(np.nonzero(face == fi)[0][0]))
    rows = np.array(sorted(chosen), dtype=np.int64)
    if len(rows) > p.max_points:
        rows = rows[np.linspace(0, len(rows) - 1, p.max_points).astype(int)]
    return cl[rows], P[rows], n[rows], face[rows], np.array([len(cl)])


def face_areas(part: NominalPart) -> np.ndarray:
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    if not hasattr(part, "_face_areas"):
        out = []
        for f in part.part.faces:
            g = GProp_GProps()
            BRepGProp.SurfaceProperties_s(f, g)
            out.append(g.Mass())
        part._face_areas = np.array(out)  # type: ignore[attr-defined]
    return part._face_areas  # type: ignore[attr-defined]


def require_plannable(path: Toolpath, part: NominalPart) -> None:
    """A plan's contact points come from the drop-cutter of each tool: refuse a toolpath with
    a tool whose drop-cutter refuses a face of the part (cone_drop.ConeDropper), naming it."""
    for t in path.tools or []:
        try:
            part.tool_dropper(t)
        except ValueError as exc:
            raise ParameterError("report", f"a probe plan is made from the CL points' contacts; {exc}") from None


def probe_plan(part: NominalPart, path: Toolpath, tool_radius: float, p: PlanParams | None = None) -> Plan:
    """The plan: chosen points that the stylus reaches, and those left out with their reason."""
    require_plannable(path, part)
    p = p or PlanParams()
    t0 = time.perf_counter()
    cl, P, n, face, total = select(part, path, tool_radius, p)
    t1 = time.perf_counter()
    z_clear = part.box[5] + p.clearance
    reasons = reachability(part, P, n, z_clear, p)
    timings = {"select": t1 - t0, "reachability": time.perf_counter() - t1}
    points: list[PlanPoint] = []
    left_out: list[dict] = []
    for k in range(len(cl)):
        fid, feat = str(part.face_ids[face[k]]), str(part.face_features[face[k]])
        line = int(path.line[cl[k]])
        if reasons[k]:
            where = {"P": P[k].tolist(), "n": n[k].tolist()}
            left_out.append(
                {
                    "cl_index": int(cl[k]),
                    "toolpath_line": line,
                    "feature": feat,
                    "face": fid,
                    **where,
                    "reason": reasons[k],
                }
            )
            continue
        label = f"P{len(points) + 1:04d}"
        points.append(PlanPoint(label, feat, fid, tuple(P[k].tolist()), tuple(n[k].tolist()), int(cl[k]), line))
    return Plan(p, points, left_out, z_clear, int(total[0]), {"timings": timings})


def plan_csv(plan: Plan) -> str:
    """label,feature,face,x,y,z,i,j,k: one row per planned point (the nominal point and its
    outward normal)."""
    rows = ["label,feature,face,x,y,z,i,j,k"]
    for q in plan.points:
        rows.append(",".join([q.label, q.feature, q.face, *(f"{v:.6f}" for v in (*q.P, *q.n))]))
    return "\n".join(rows) + "\n"


def plan_json(plan: Plan) -> dict:
    """The plan as data: its parameters, the points, those left out with their reasons."""
    return {
        "parameters": dataclasses.asdict(plan.params),
        "clearance_z": plan.z_clear,
        "candidates": plan.candidates,
        "points": [dataclasses.asdict(q) for q in plan.points],
        "left_out": plan.left_out,
        "counts": {
            "points": len(plan.points),
            "left_out": len(plan.left_out),
            "features": sorted({q.feature for q in plan.points}),
        },
    }
