"""Drop-cutter of a tapered ball mill or a drill on the exact faces: `ConeDropper`, with the
same answers as `flat_drop.FlatDropper` (kernels.cone_drop says why its candidates hold the
maximum). Its slow twin is flat_drop's: `tool_clearance` and `tool_drop_reference` on the
tool's own lower surface (tip ball and cone).
"""

from __future__ import annotations

import math

import numpy as np

from cad.kinds import CONE, CYLINDER, NURBS, SPHERE, TORUS
from service.geometry.ball_drop import Drop, DropCutter
from service.geometry.flat_drop import MARK_CELL, MAX_MARK_CELLS, mark_boxes, marks_of
from service.geometry.grid import xy_index
from service.geometry.kernels.ball_drop_faces import VERTICAL
from service.geometry.kernels.cone_drop import BOX, CM_ROW, MK_FACE, cone_drop_many, nurbs_grid
from service.geometry.kernels.flat_drop import MK_ARC, MK_CURVE, MK_LINE, MK_POINT, MK_ROW, MK_SEG
from service.geometry.projection import Projector

NURBS_GRID = 48  # points per side of a NURBS patch's grid
SLOPE_MARGIN = 0.02  # a curved NURBS patch whose grid's n_z comes this near sin(alpha) is searched
PLANAR = 1e-9  # a NURBS face whose normals differ less than this is planar


def half_angle(tool) -> float:
    """The cone's half-angle (radians): a tapered tool's taper, a drill's half point angle."""
    return math.radians(tool.taper_angle if tool.shape == "tapered" else tool.point_angle / 2)


class ConeDropper:
    """The drop-cutter of a tapered ball mill or a drill over a projector's solid. Heights
    are of the tool's 'centre' CL point: the tip ball's centre (rt above the tip), a
    drill's tip; `tips` gives the tip."""

    def __init__(self, projector: Projector, tool, tip_balls: DropCutter, points: DropCutter):
        if tool.shape not in ("tapered", "drill"):
            raise ValueError(f"a ConeDropper is for tapered tools and drills, not a {tool.shape} tool")
        self.tool, self.projector = tool, projector
        self.row = np.ascontiguousarray(tool.row())
        self.r = tool.tip_radius if tool.shape == "tapered" else 0.0
        self.rho_max = tool.rho_max
        self.rim = float(tool.height(self.rho_max))  # L: the rim's height above the tip
        self.sa = math.sin(half_angle(tool))
        if abs(tip_balls.R - self.r) > 1e-12 or points.R != 0:
            raise ValueError("the tip ball's drop-cutter and the solid's height field (R = 0) are needed")
        self._refuse_faces()
        self.balls, self.points = tip_balls, points
        fs = projector.fs
        marks = marks_of(projector)
        zcol = {MK_POINT: 3, MK_SEG: 5, MK_ARC: 10}
        keep = [i for i, m in enumerate(marks) if int(m[0]) in (MK_LINE, MK_CURVE) or np.isfinite(m[zcol[int(m[0])]])]
        edges = marks[keep]  # the solid's vertices and edges (not the ball's face summits)
        grids = self._nurbs_grids()
        faces = [f for f in range(fs.n_faces) if self._curved(f) or f in grids]
        slot = {f: k for k, f in enumerate(grids)}
        self.grids = np.ascontiguousarray(np.stack(list(grids.values())) if grids else np.zeros((1, 1, 1, 6)))
        rows = np.full((len(edges) + len(faces), CM_ROW), math.nan)
        rows[: len(edges), :MK_ROW] = edges
        box = np.zeros((len(rows), 6))
        box[: len(edges)] = mark_boxes(edges) if len(edges) else box[:0]
        for i, f in enumerate(faces):
            rows[len(edges) + i, :4] = [MK_FACE, f, fs.box[f, 5], slot.get(f, -1)]
            box[len(edges) + i] = fs.box[f]
        rows[:, BOX : BOX + 4] = box[:, [0, 1, 3, 4]]
        self.marks = np.ascontiguousarray(rows)
        reach = self.rho_max
        self.mindex = xy_index(box, reach, reach + 1.0, MARK_CELL, MAX_MARK_CELLS)
        # the height field's items within the rim's reach, highest first: what the rim can meet
        self.rindex = xy_index(points.items.box, reach, reach + 1.0, MARK_CELL, MAX_MARK_CELLS)

    def _curved(self, f: int) -> bool:
        """Whether face f can hold the cone inside, in closed form (a plane or a vertical
        cylinder cannot; a NURBS patch may, through its grid)."""
        fs = self.projector.fs
        k = fs.kind[f]
        if k == CYLINDER:
            return abs(fs.frame[f, 3, 2]) < VERTICAL
        return k in (CONE, SPHERE, TORUS)

    def _refuse_faces(self) -> None:
        """A torus with a tilted axis: its contacts with the cone are not in kernels.cone_drop's
        list."""
        fs = self.projector.fs
        for f in range(fs.n_faces):
            if fs.kind[f] == TORUS and abs(fs.frame[f, 3, 2]) < VERTICAL:
                raise ValueError(
                    f"no drop-cutter yet for a {self.tool.describe()} over a torus with a tilted axis (face {f})"
                )

    def _nurbs_grids(self) -> dict[int, np.ndarray]:
        """Per curved NURBS patch whose normals come within SLOPE_MARGIN of the cone's slope
        (n_z = sin α): its grid of points (NURBS_GRID × NURBS_GRID, u v x y z inside), where
        the kernel looks for the cone's contacts inside it."""
        p, fs = self.projector, self.projector.fs
        out = {}
        for f in np.nonzero(fs.kind == NURBS)[0]:
            sid = int(p.nurbs.surf_id[f])
            grid, normals = nurbs_grid(int(f), sid, NURBS_GRID, p.surf.uv, p.surf.sgn, p.trim, p.nurbs)
            ns = normals.reshape(-1, 3)
            ns = ns[np.abs(ns).sum(axis=1) > 0]
            if not len(ns) or np.ptp(ns, axis=0).max() <= PLANAR:
                continue  # planar: its maximum is on its edges, the rim or the ball
            if ns[:, 2].min() - SLOPE_MARGIN < self.sa < ns[:, 2].max() + SLOPE_MARGIN:
                out[int(f)] = grid
        return out

    def _run(self, xs, ys, stops):
        b, z = self.balls, self.points
        return cone_drop_many(xs, ys, stops, self.row, b._args, z._args, self.marks, self.mindex, self.rindex,
                              self.grids)  # fmt: skip

    def contacts(self, xs, ys):
        """(z, P, n, C): the centre heights (NaN: nothing under the tool), the contact points,
        the solid's outward normals there, and the axis XY (n, 2)."""
        xs = np.ascontiguousarray(np.asarray(xs, float).ravel())
        ys = np.ascontiguousarray(np.asarray(ys, float).ravel())
        tip, P, N = self._run(xs, ys, np.full(len(xs), 1e300))
        return tip + self.r, P, N, np.column_stack([xs, ys])

    def drop(self, xs, ys) -> Drop:
        """As DropCutter.drop, for the tool's centre (kind and index not tracked: -1)."""
        z, P, N, _ = self.contacts(xs, ys)
        n = len(z)
        return Drop(z, np.full(n, -1), np.full(n, -1), P, N)

    def tips(self, xs, ys) -> np.ndarray:
        return self.contacts(xs, ys)[0] - self.r

    def blocked(self, tips, slack: float) -> np.ndarray:
        """(n,) bool: the tool dropped over each tip position stops more than slack above."""
        t = np.asarray(tips, float).reshape(-1, 3)
        lim = np.ascontiguousarray(t[:, 2] + slack)
        z = self._run(np.ascontiguousarray(t[:, 0]), np.ascontiguousarray(t[:, 1]), lim)[0]
        return z > lim

    def touching(self, P: np.ndarray, n: np.ndarray) -> np.ndarray:
        """(k, 3) tip positions at which the tool touches each point P with its surface's
        normal -n there: the tip ball (a drill: its point) where n is no steeper than the
        cone, the rim where it is steeper (the cone's own normal is one slope only)."""
        P, n = np.asarray(P, float).reshape(-1, 3), np.asarray(n, float).reshape(-1, 3)
        h = np.hypot(n[:, 0], n[:, 1])
        on_ball = n[:, 2] >= self.sa
        c = P + self.r * n
        ball = np.column_stack([c[:, :2], c[:, 2] - self.r])
        w = np.where(h > 1e-12, 1.0 / np.maximum(h, 1e-300), 0.0)
        rim = np.column_stack([P[:, :2] + self.rho_max * n[:, :2] * w[:, None], P[:, 2] - self.rim])
        return np.where(on_ball[:, None], ball, rim)
