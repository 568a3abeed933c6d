"""Drop-cutter of any end mill on the exact faces: the ball's (`DropCutter`) as it is, a flat
or a bull-nose end mill as the union of the balls of its corner radius over its flat disc
(`kernels.flat_drop` says why the maximum over the disc is found exactly).

`FlatDropper` is the fast path; `tool_clearance` and `tool_drop_reference` its slow,
obviously correct twin: the exact signed distance (the projection) of a dense sampling of
the tool's lower surface, its smallest values refined by Nelder-Mead, and a bisection on
the tool's height where that clearance changes sign.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from cad.kinds import CONE, CYLINDER, E_CIRCLE, E_LINE, NURBS, SPHERE, TORUS
from service.geometry.ball_drop import Drop, DropCutter
from service.geometry.grid import xy_index
from service.geometry.kernels.ball_drop import edge_xyz
from service.geometry.kernels.flat_drop import (
    MK_ARC,
    MK_CURVE,
    MK_LINE,
    MK_POINT,
    MK_ROW,
    MK_SEG,
    tool_blocked_many,
    tool_drop_many,
)
from service.geometry.kernels.nurbs import surface_derivs
from service.geometry.projection import Projector

FLAT_Z = 1e-9  # mm: an edge whose height varies less than this is horizontal
VERTICAL_N = 1e-9  # |n_xy| below this: a vertical normal
CURVE_SAMPLES = 400
NURBS_GRID = 64
CURVE_PIECE = 0.5  # mm: a curved edge's pieces, each searched for the cap's maximum over the disc
CURVE_Z_SLACK = 1e-3  # mm over a piece's sampled top: its bound (a 0.5 mm piece bulges less)
CURVE_BOX_SLACK = 1e-3  # mm around its sampled XY extent
MARK_CELL = 1.0  # mm
MAX_MARK_CELLS = 400_000


def _unit(v):
    return v / np.linalg.norm(v)


def _golden_max(f, a: float, b: float, tol: float = 1e-13) -> float:
    g = (math.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    while b - a > tol:
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return (a + b) / 2


def marks_of(projector: Projector) -> np.ndarray:
    """The marks of a projector's solid, computed once and kept with it."""
    marks = getattr(projector, "_tool_marks", None)
    if marks is None:
        marks = np.ascontiguousarray(_marks(projector))
        projector._tool_marks = marks  # type: ignore[attr-defined]
    return marks


def _marks(projector: Projector) -> np.ndarray:
    """(m, MK_ROW): the solid's places where a ball can rest with a vertical contact normal
    (see kernels.tool_drop): vertices, horizontal edges, edges' highest points, faces'
    points and lines of vertical normal."""
    fs = projector.fs
    rows: list[list[float]] = []
    nan = math.nan

    def point(x, y, z=nan):
        rows.append([MK_POINT, x, y, z])

    def seg(a, b, z=nan):
        rows.append([MK_SEG, a[0], a[1], b[0], b[1], z])

    def arc(c, r, t0, t1, X, Y, z=nan):
        rows.append([MK_ARC, c[0], c[1], r, t0, t1, X[0], X[1], Y[0], Y[1], z])

    for p in fs.vert_xyz:
        point(*p)
    edges, nurbs = projector.edges, projector.nurbs
    for e, kind in enumerate(fs.edge_kind):
        g = fs.edge_geo[e]
        if kind == E_LINE:
            a, b = g[:3], g[3:6]
            if np.hypot(*(b[:2] - a[:2])) <= 1e-12:
                continue  # vertical: its upper vertex is a mark
            if abs(b[2] - a[2]) <= FLAT_Z:
                seg(a, b, (a[2] + b[2]) / 2)
            else:  # sloped: its cap's maximum over the disc in the kernel (a concave search)
                rows.append([MK_LINE, *a, *b])
            continue
        # a curved edge: its points every CURVE_STEP (the corner ball's cap over each, in the
        # kernel) and its highest points exactly; a horizontal circle as one arc mark
        if kind == E_CIRCLE:
            c, X, Y, Z, r, t0, t1 = g[:3], g[3:6], g[6:9], g[9:12], g[12], g[13], g[14]
            if abs(Z[2]) >= 1 - 1e-12:
                arc(c, r, t0, t1, X, Y, c[2])
                continue
            t = math.atan2(Y[2], X[2])
            while t < t0:
                t += 2 * math.pi
            if t <= t1:
                point(*(c + r * (math.cos(t) * X + math.sin(t) * Y)))
        t0, t1 = (g[13], g[14]) if kind == E_CIRCLE else (g[1], g[2])
        ts = np.linspace(t0, t1, CURVE_SAMPLES)
        pts = np.array([edge_xyz(e, t, edges, nurbs) for t in ts])
        length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        cuts = np.linspace(t0, t1, max(2, int(math.ceil(length / CURVE_PIECE)) + 1))
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):  # pieces, each searched in the kernel
            inner = np.array([edge_xyz(e, t, edges, nurbs) for t in np.linspace(a, b, 9)])
            rows.append([MK_CURVE, e, a, b, inner[:, 2].max() + CURVE_Z_SLACK, *inner[:, :2].min(axis=0),
                         *inner[:, :2].max(axis=0)])  # fmt: skip
        z = pts[:, 2]
        if np.ptp(z) > FLAT_Z:
            for i in range(1, len(ts) - 1):
                if z[i] >= z[i - 1] and z[i] >= z[i + 1]:
                    t = _golden_max(lambda s, e=e: edge_xyz(e, s, edges, nurbs)[2], ts[i - 1], ts[i + 1])
                    point(*edge_xyz(e, t, edges, nurbs))
    up = np.array([0.0, 0.0, 1.0])
    for f in range(fs.n_faces):
        k = fs.kind[f]
        Og, X, Y, Z = fs.frame[f]
        u0, u1, v0, v1 = fs.uv[f]
        if k == SPHERE:
            point(Og[0], Og[1])  # the top and the bottom are over the centre
        elif k == CYLINDER and abs(Z[2]) <= 1e-9:
            side = _unit(up - Z[2] * Z) * fs.prm[f, 0]
            for s in (1.0, -1.0):
                seg(Og + s * side + v0 * Z, Og + s * side + v1 * Z)
        elif k == CONE:
            R0, beta = fs.prm[f]

            def nxy(u, X=X, Y=Y, Z=Z, beta=beta):
                radial = math.cos(u) * X + math.sin(u) * Y
                n = math.cos(beta) * radial - math.sin(beta) * Z
                return float(n[0] ** 2 + n[1] ** 2)

            us = np.linspace(0, 2 * math.pi, 721)
            vals = np.array([nxy(u) for u in us])
            for i in range(1, len(us) - 1):
                if vals[i] <= vals[i - 1] and vals[i] <= vals[i + 1]:
                    u = _golden_max(lambda s: -nxy(s), us[i - 1], us[i + 1])
                    if math.sqrt(nxy(u)) <= VERTICAL_N * 1e3:
                        radial = math.cos(u) * X + math.sin(u) * Y

                        ends = [Og + (R0 + v * math.sin(beta)) * radial + v * math.cos(beta) * Z for v in (v0, v1)]
                        seg(*ends)
        elif k == TORUS:
            Rm = fs.prm[f, 0]
            if abs(Z[2]) >= 1 - 1e-12:
                arc(Og, Rm, 0.0, 2 * math.pi, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
            else:
                w = _unit(up - Z[2] * Z) * Rm
                for s in (1.0, -1.0):
                    point(*(Og + s * w)[:2])
        elif k == NURBS:
            sid = int(projector.nurbs.surf_id[f])
            us, vs = np.linspace(u0, u1, NURBS_GRID), np.linspace(v0, v1, NURBS_GRID)
            n = projector.nurbs
            z = np.array([[surface_derivs(sid, u, v, n.s_int, n.s_knots, n.s_poles)[0, 0, 2] for v in vs] for u in us])
            for i in range(1, NURBS_GRID - 1):
                for j in range(1, NURBS_GRID - 1):
                    w = z[i - 1 : i + 2, j - 1 : j + 2]
                    if z[i, j] < w.max():
                        continue
                    uv = _summit(sid, us[i], vs[j], n, (u0, u1, v0, v1))
                    S = surface_derivs(sid, uv[0], uv[1], n.s_int, n.s_knots, n.s_poles)[0, 0]
                    point(S[0], S[1])
    out = np.full((len(rows), MK_ROW), math.nan)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


def _summit(sid, u, v, n, bounds):
    """Newton on z_u = z_v = 0 from a grid maximum (kept where it does not converge)."""
    u0, u1, v0, v1 = bounds
    for _ in range(30):
        D = surface_derivs(sid, u, v, n.s_int, n.s_knots, n.s_poles)
        g = np.array([D[1, 0, 2], D[0, 1, 2]])
        H = np.array([[D[2, 0, 2], D[1, 1, 2]], [D[1, 1, 2], D[0, 2, 2]]])
        try:
            step = np.linalg.solve(H, g)
        except np.linalg.LinAlgError:
            break
        u, v = min(max(u - step[0], u0), u1), min(max(v - step[1], v0), v1)
        if np.hypot(*step) < 1e-14:
            break
    return u, v


def mark_boxes(marks: np.ndarray) -> np.ndarray:
    box = np.zeros((len(marks), 6))
    for i, m in enumerate(marks):
        k = int(m[0])
        if k == MK_POINT:
            xs, ys = [m[1]], [m[2]]
        elif k == MK_SEG:
            xs, ys = [m[1], m[3]], [m[2], m[4]]
        elif k == MK_LINE:
            xs, ys = [m[1], m[4]], [m[2], m[5]]
        elif k == MK_CURVE:
            xs, ys = [m[5] - CURVE_BOX_SLACK, m[7] + CURVE_BOX_SLACK], [m[6] - CURVE_BOX_SLACK, m[8] + CURVE_BOX_SLACK]
        else:
            xs, ys = [m[1] - m[3], m[1] + m[3]], [m[2] - m[3], m[2] + m[3]]
        box[i] = [min(xs), min(ys), 0.0, max(xs), max(ys), 0.0]
    return box


class FlatDropper:
    """The drop-cutter of one tool (service.toolpath.cutters.Tool) over a projector's solid.
    Heights are of the corner-ball centre — the tool's 'centre' CL point: the ball's
    centre, the bull-nose's corner circle (r above the tip), the flat end's tip."""

    def __init__(self, projector: Projector, tool, balls: DropCutter | None = None):
        if tool.shape not in ("ball", "flat", "bull"):
            raise ValueError(f"a FlatDropper is for ball, flat and bull-nose tools (a {tool.shape} tool: ConeDropper)")
        self.tool = tool
        self.r = tool.centre_height  # the corner radius: a ball's R, a flat end's 0
        self.rho = tool.R - self.r if tool.shape != "ball" else 0.0
        self.balls = balls if balls is not None else DropCutter(projector, self.r)
        self.projector = projector
        if self.rho > 0:
            self.marks = marks_of(projector)
            box = mark_boxes(self.marks)
            self.mindex = xy_index(box, self.rho + self.r, self.rho + self.r + 1.0, MARK_CELL, MAX_MARK_CELLS)
            # the ball drop-cutter's items within the tool's reach, highest first: their top
            # bounds what the disc can meet
            items = self.balls.items
            self.bindex = xy_index(items.box, self.rho + self.r, self.rho + self.r + 1.0, MARK_CELL, MAX_MARK_CELLS)
        else:  # a ball: its own drop-cutter, no disc
            self.marks = np.zeros((1, MK_ROW))
            self.mindex = self.bindex = xy_index(np.zeros((1, 6)), 0.0, 1.0, MARK_CELL, 16)

    def drop(self, xs, ys) -> Drop:
        """As DropCutter.drop, for the tool's centre: z (n,) the centre height (NaN where
        the tool meets nothing), the contact point and its normal; for a flat or bull-nose
        end, kind and index are not tracked (-1): see `contacts` for the holding ball."""
        if self.rho <= 0:
            return self.balls.drop(xs, ys)
        z, P, N, _ = self.contacts(xs, ys)
        n = len(z)
        return Drop(z, np.full(n, -1), np.full(n, -1), P, N)

    def contacts(self, xs, ys):
        """(z, P, n, C): the centre heights, the contact points, the normals there, and the
        XY (n, 2) of the corner ball that touches (its centre at (C, z))."""
        xs = np.ascontiguousarray(np.asarray(xs, float).ravel())
        ys = np.ascontiguousarray(np.asarray(ys, float).ravel())
        if self.rho <= 0:
            d = self.balls.drop(xs, ys)
            return d.z, d.P, d.n, np.column_stack([xs, ys])
        return tool_drop_many(xs, ys, self.r, self.rho, *self.balls._args, self.marks, self.mindex, self.bindex)

    def tips(self, xs, ys) -> np.ndarray:
        return self.drop(xs, ys).z - self.r

    def blocked(self, tips, slack: float) -> np.ndarray:
        """(n,) bool: the tool dropped over each tip position stops more than slack above."""
        t = np.ascontiguousarray(np.asarray(tips, float).reshape(-1, 3))
        if self.rho <= 0:
            return self.balls.blocked(t + np.array([0.0, 0.0, self.r]), slack)
        return tool_blocked_many(
            t, self.r, self.rho, float(slack), *self.balls._args, self.marks, self.mindex, self.bindex
        )

    def touching(self, P: np.ndarray, n: np.ndarray) -> np.ndarray:
        """(k, 3) tip positions at which the tool touches each point P with its surface's
        normal -n there (the tool's point whose outward normal is -n): the corner ball's
        centre at C = P + r n, and the axis rho beyond C along n's XY (the tool rests on a
        slope with its uphill corner: n leans away from it, towards the axis)."""
        P, n = np.asarray(P, float).reshape(-1, 3), np.asarray(n, float).reshape(-1, 3)
        c = P + self.r * n
        h = np.hypot(n[:, 0], n[:, 1])
        w = np.where(h > VERTICAL_N, 1.0 / np.maximum(h, 1e-300), 0.0)
        axis = c[:, :2] + self.rho * n[:, :2] * w[:, None]
        return np.column_stack([axis, c[:, 2] - self.r])


# ----------------------------------------------------------------------------- the slow twin

TWIN_PHI = 720
TWIN_RADIAL = 24


def _lower_surface(tool):
    """(params -> points) of the tool's lower surface about a tip at the origin, and the
    dense starting samples: a ball's or a bull-nose's corner torus (phi, theta) and flat
    disc (phi, s); a tapered tool's tip ball (phi, theta) and cone (phi, s); a drill's cone."""

    # the bounded parameters as sin^2 of free ones: a minimum on the boundary (the disc's
    # rim, the torus's bottom circle or its equator, the cone's ends) is then an interior one
    # of a smooth function, which Nelder-Mead finds
    r = tool.centre_height  # the corner's (a ball's R) or the tip ball's radius
    (rho_t, h_t), k, rho_max = tool.cone_start, tool.slope, tool.rho_max
    conic = tool.shape in ("tapered", "drill")
    rho = 0.0 if conic else tool.R - r  # the flat disc
    top = math.atan(k) if conic else math.pi / 2  # the tip ball's cap ends at pi/2 - alpha, where the cone starts

    def torus(p):
        phi, b = p
        th = top * math.sin(b) ** 2
        w = rho + r * math.sin(th)
        return np.array([w * math.cos(phi), w * math.sin(phi), r - r * math.cos(th)])

    def disc(p):
        phi, a = p
        s = math.sin(a) ** 2
        return np.array([rho * s * math.cos(phi), rho * s * math.sin(phi), 0.0])

    def cone(p):
        phi, a = p
        w = rho_t + (rho_max - rho_t) * math.sin(a) ** 2
        return np.array([w * math.cos(phi), w * math.sin(phi), h_t + k * (w - rho_t)])

    phis = np.linspace(0, 2 * math.pi, TWIN_PHI, endpoint=False)
    seeds = []
    if r > 0:
        for th in np.linspace(0, top, TWIN_RADIAL):
            seeds += [(torus, (p, math.asin(math.sqrt(th / top)))) for p in (phis if th > 0 else phis[:1])]
    if rho > 0:
        for s in np.linspace(0, 1, TWIN_RADIAL):
            seeds += [(disc, (p, math.asin(math.sqrt(s)))) for p in (phis if s > 0 else phis[:1])]
    if conic:
        for s in np.linspace(0, 1, 2 * TWIN_RADIAL):
            seeds += [
                (cone, (p, math.asin(math.sqrt(s)))) for p in (phis if s > 0 or tool.shape == "tapered" else phis[:1])
            ]
    return seeds


def tool_clearance(projector: Projector, tool, x: float, y: float, tip_z: float, refine: int = 6) -> float:
    """The smallest signed distance (mm, negative inside) from the tool's lower surface,
    its tip at (x, y, tip_z), to the solid: a dense sampling, its smallest values refined."""
    seeds = _lower_surface(tool)
    base = np.array([x, y, tip_z])
    pts = np.array([fn(p) for fn, p in seeds]) + base
    e = projector.project(pts).e
    best = float(e.min())
    for i in np.argsort(e)[:refine]:
        fn, p0 = seeds[i]

        def d(p, fn=fn):
            return float(projector.project((fn(p) + base)[None]).e[0])

        # a first simplex of the samples' spacing (the default's 5 % of a parameter is
        # nothing at the tool's bottom, where it is 0)
        p0 = np.array(p0)
        simplex = [p0, p0 + [2 * math.pi / TWIN_PHI, 0.0], p0 + [0.0, 0.05]]
        opts = {"xatol": 1e-12, "fatol": 1e-15, "maxiter": 600, "initial_simplex": simplex}
        res = minimize(d, p0, method="Nelder-Mead", options=opts)
        best = min(best, float(res.fun))
    return best


def tool_drop_reference(projector: Projector, tool, x: float, y: float, lo: float, hi: float) -> float:
    """The tip height at which the tool comes to rest over (x, y): bisection between a
    blocked height lo and a free one hi on the sign of `tool_clearance`."""
    if tool_clearance(projector, tool, x, y, hi) < 0 or tool_clearance(projector, tool, x, y, lo) >= 0:
        raise ValueError("lo must be blocked and hi free")
    for _ in range(60):
        mid = (lo + hi) / 2
        if tool_clearance(projector, tool, x, y, mid) >= 0:
            hi = mid
        else:
            lo = mid
        if hi - lo < 1e-11:
            break
    return hi
