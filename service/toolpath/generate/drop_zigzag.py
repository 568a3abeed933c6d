"""Reference toolpaths on the exact faces: the two CAM techniques the paper certified (§5).

Technique a — inverse offset (`drop_cutter_zigzag`): zig-zag passes parallel to xOz, each CL
point from the exact drop-cutter. The step-over comes from the scallop height hc: the flat
formula s = 2 sqrt(2 R hc - hc^2) (a bull-nose's: its flat plus its corners'), or
(curvature-aware, the default) a step fitted pass by pass so that the cusp between two
passes stays under hc: a ball's where the two balls' circles meet in the plane normal to the
pass, a bull-nose's where the two swept tools' envelopes cross between the contacts, and the
envelope between them (both measured by their exact distance to the part). A flat end keeps
the flat step-over (its diameter): on a slope it leaves a staircase no step-over brings
under hc. Along a pass the CL points are spaced by
the chordal deviation Mt: a base sampling is refined until the chord's midpoint is within
Mt/2 of the exact drop-cutter height, then decimated back to the fewest points whose chords
stay within Mt/2 of every sample. Where the drop-cutter height jumps (the ball leaving an
edge for the floor, the exact 2R slot), the path climbs or descends vertically on the low
side, where the ball is free.
"""

from __future__ import annotations

import math

import numpy as np

from cad.kinds import CYLINDER, FACE, PLANE
from service.errors import ParameterError
from service.geometry.kernels.ball_drop_faces import EXACT_FIT
from service.geometry.kernels.cusps import cusps, envelope_between
from service.geometry.kernels.paths import decimate
from service.geometry.nominal import NominalPart
from service.toolpath.cutters import Tool
from service.toolpath.generate.offset import SAFE_CLEARANCE
from service.toolpath.generate.params import (
    BASE_SPACING,
    GenerateLimits,
    GenerateParams,
    flat_step_over,
    plane_scallop,
    profile_radius,
    profile_step_over,
    to_toolpath,
    tool_of,
)
from service.toolpath.model import Reference, Toolpath

MIN_INTERVAL = 1e-3  # mm: a chord still failing at this length spans a jump of the height
MAX_REFINE = 12  # halvings of BASE_SPACING at most
STEP_RANGE = (0.25, 4.0)  # the curvature-aware step-over within these multiples of the flat one
OVERRUN = 0.7  # passes run this many R past the part's extent (0.7 sqrt 2 < 1: the corners too)


class _Line:
    """The drop-cutter along one straight XY line, refined and decimated to Mt."""

    def __init__(self, dropper, a, b, tol, extra_t=()):
        self.dropper, self.a, self.b, self.tol = dropper, np.asarray(a, float), np.asarray(b, float), tol
        L = float(np.hypot(*(self.b - self.a)))
        self.length = L
        n = max(1, int(math.ceil(L / BASE_SPACING)))
        t = np.linspace(0.0, 1.0, n + 1)
        extra = np.asarray([x for x in extra_t if 0.0 < x < 1.0], float)
        self.t = np.unique(np.concatenate([t, extra]))
        self.z, self.kind, self.P = self._drop(self.t)

    def _drop(self, t):
        xy = self.a + np.outer(t, self.b - self.a)
        d = self.dropper.drop(xy[:, 0], xy[:, 1])
        return d.z, d.kind, d.P

    def refine(self):
        """Halve every interval whose chord misses the height at its middle by more than
        tol, until none does; one still failing at MIN_INTERVAL spans a jump."""
        t, z = self.t, self.z
        todo = np.ones(len(t) - 1, bool)
        jump = np.zeros(len(t) - 1, bool)
        for _ in range(MAX_REFINE + 1):
            idx = np.nonzero(todo)[0]
            if not len(idx):
                break
            mid = 0.5 * (t[idx] + t[idx + 1])
            zm = self._drop(mid)[0]
            with np.errstate(invalid="ignore"):
                bad = np.abs(zm - 0.5 * (z[idx] + z[idx + 1])) > self.tol
            short = (t[idx + 1] - t[idx]) * self.length < MIN_INTERVAL
            jump[idx[bad & short]] = True
            sp = bad & ~short
            split = idx[sp]
            todo[:] = False
            t = np.insert(t, split + 1, mid[sp])
            z = np.insert(z, split + 1, zm[sp])
            todo = np.insert(todo, split + 1, True)
            jump = np.insert(jump, split + 1, False)
            todo[split + np.arange(len(split))] = True
        self.t, self.z, self.jump = t, z, jump

    def points(self) -> np.ndarray:
        """The CL points (k, 3) after decimation, with the vertical moves of the jumps: up
        at the lower end's position, then across at the higher height."""
        t, z, jump = self.t, self.z, self.jump
        keep = np.zeros(len(t), bool)
        keep[:-1] |= jump
        keep[1:] |= jump
        mask = decimate(t, z, keep, self.tol)
        xy = self.a + np.outer(t, self.b - self.a)
        pts = []
        for i in np.nonzero(mask)[0]:
            pts.append((xy[i, 0], xy[i, 1], z[i]))
            if i < len(t) - 1 and jump[i]:
                if z[i] < z[i + 1]:
                    pts.append((xy[i, 0], xy[i, 1], z[i + 1]))  # climb where the ball is free
                else:
                    pts.append((xy[i + 1, 0], xy[i + 1, 1], z[i]))  # across, then down
        return np.asarray(pts, float).reshape(-1, 3)


def _exact_fit_crossings(part: NominalPart, R: float, a, b) -> list[float]:
    """Parameters along the XY segment a-b where it crosses the axis of a concave cylinder
    of radius R: the ball fits there exactly and only there (the 2R slot), so those
    abscissae are sampled too."""
    fs = part.projector.fs
    out = []
    d = np.asarray(b, float) - np.asarray(a, float)
    for f in np.nonzero((fs.kind == CYLINDER) & (fs.sgn < 0) & (np.abs(fs.prm[:, 0] - R) <= EXACT_FIT))[0]:
        o, Z = fs.frame[f, 0], fs.frame[f, 3]
        h = Z[:2]
        den = d[0] * h[1] - d[1] * h[0]
        if abs(den) < 1e-12:
            continue
        w = o[:2] - np.asarray(a, float)
        t = (w[0] * h[1] - w[1] * h[0]) / den
        out.append(float(t))
    return out


def _scallop(projector, Ca, Cb, Pa, Pb, ka, kb) -> np.ndarray:
    """Cusp height between two passes at each x of pass a: in the plane normal to pass a's
    direction there (the swept balls' sections are circles of radius R in it), the lower
    intersection K of the two circles, and its exact distance to the part. NaN where the two
    contacts do not lie on one smooth stretch of surface (an edge, a wall between them,
    normals over 30 deg apart, a pass steeper than 70 deg): the cusp is then no scallop."""
    R = np.linalg.norm(Ca - Pa, axis=1)
    na, nb = (Ca - Pa) / R[:, None], (Cb - Pb) / R[:, None]
    # pass a's direction at x is normal to its contact normal (the offset surface's):
    # t ~ (n_z, 0, -n_x), and e2 = (n_x, 0, n_z) normalised is normal to t and to y
    w = np.hypot(na[:, 0], na[:, 2])
    e2 = np.column_stack([na[:, 0], np.zeros(len(w)), na[:, 2]]) / np.maximum(w, 1e-300)[:, None]
    slope = -na[:, 0] / np.maximum(na[:, 2], 1e-300)
    # pass b's swept ball crosses that plane near Cb - ((Cb - Ca) . t) t, where its section
    # is a circle of radius R too: in the plane, (dy, dw) from Ca
    D = Cb - Ca
    dy, dw = D[:, 1], np.sum(D * e2, axis=1)
    L = np.hypot(dy, dw)
    Ls = np.maximum(L, 1e-300)
    a = L / 2
    hh = R * R - a * a
    ok = (
        (ka == FACE)
        & (kb == FACE)
        & (hh > 1e-6 * R * R)
        & (L > 1e-9)
        & (np.abs(slope) < 2.75)
        & (np.sum(na * nb, axis=1) > math.cos(math.radians(30)))
    )
    h = np.full(len(Ca), np.nan)
    if not ok.any():
        return h
    hs = np.sqrt(np.maximum(hh, 0)) / Ls
    py, pw = dw * hs, -dy * hs  # perpendicular to Ca -> Cb', of length sqrt(hh)
    flip = pw > 0
    py, pw = np.where(flip, -py, py), np.where(flip, -pw, pw)  # the lower intersection
    ky, kw = a * dy / Ls + py, a * dw / Ls + pw
    K = Ca + ky[:, None] * np.array([0.0, 1.0, 0.0]) + kw[:, None] * e2
    h[ok] = projector.project(K[ok]).e
    return h


ENVELOPE_SAMPLES = 7  # heights of the two passes' envelope read between them, besides the cusp


def _contacts(projector, P) -> tuple[np.ndarray, np.ndarray]:
    """(face, support) of each contact point P (-1 where the tool meets nothing)."""
    face, support = np.full(len(P), -1), np.full(len(P), -1)
    on = np.all(np.isfinite(P), axis=1)
    if on.any():
        proj = projector.project(P[on])
        face[on], support[on] = proj.face, proj.support
    return face, support


def _tool_scallop(projector, tool, Ca, Cb, Pa, Pb, na, nb, ca, cb) -> np.ndarray:
    """The most material two passes of a bull-nose (or any tool of service.toolpath.cutters)
    leave between them, at each contact of pass a: on the vertical plane through that contact
    across the passes, the exact distance to the part of the point between the two contacts
    where the passes' swept envelopes cross (the cusp) and of ENVELOPE_SAMPLES points of
    their lower envelope between the contacts (a flat bottom over a curved surface leaves
    material away from its contact too). The contacts, not the axes, bound the gap: a tool on a
    slope touches off its axis, and the material between the axes is cut by other passes.

    Ca, Cb: the passes' centre points (the corner circle's: tip + r) at the same xs; Pa, Pb:
    their contacts, na, nb: the normals there, ca, cb: their (face, support) (_contacts).
    NaN where the two contacts do not lie on one smooth stretch of surface, as in _scallop
    (normals over 30 deg apart, a pass steeper than 70 deg, a contact on an edge, contacts not
    across from each other); envelope points over another face than the contacts' or turned
    away from them are out of the tool's reach whatever the step (a groove narrower than the
    tool, the side of a block holding the flat bottom up), not scallop."""
    lift = tool.centre_height
    xs, ya, yb = Ca[:, 0], float(Ca[0, 1]), float(Cb[0, 1])
    za, zb = Ca[:, 2] - lift, Cb[:, 2] - lift
    slope = -na[:, 0] / np.maximum(na[:, 2], 1e-300)
    ok = (
        np.all(np.isfinite(Pa), axis=1)
        & np.all(np.isfinite(Pb), axis=1)
        & (np.abs(Pb[:, 0] - Pa[:, 0]) <= yb - ya)  # b's contact across from a's
        & (np.abs(slope) < 2.75)
        & (np.sum(na * nb, axis=1) > math.cos(math.radians(30)))
    )
    h = np.full(len(Ca), np.nan)
    k = np.nonzero(ok)[0]
    if not len(k):
        return h
    X, lo, hi = Pa[k, 0], Pa[k, 1], Pb[k, 1]
    gap = hi > lo  # contacts that overlap (or cross) leave no gap: no cusp
    h[k[~gap]] = 0.0
    k, X, lo, hi = k[gap], X[gap], lo[gap], hi[gap]
    if not len(k):
        return h
    row = tool.row()
    top = cusps(xs, ya, za, yb, zb, row, X, lo, hi)
    m = ENVELOPE_SAMPLES
    Y = lo[:, None] + (hi - lo)[:, None] * (np.arange(1, m + 1) / (m + 1))[None, :]
    env = envelope_between(xs, ya, za, yb, zb, row, X, Y)
    pts = np.empty((len(k), m + 1, 3))
    pts[:, 0] = np.column_stack([X, top[:, 0], top[:, 1]])
    pts[:, 1:, 0] = X[:, None]
    pts[:, 1:, 1] = Y
    pts[:, 1:, 2] = env
    fine = np.all(np.isfinite(pts[:, :, 2]), axis=1)
    k, pts = k[fine], pts[fine]
    if not len(k):
        return h
    proj = projector.project(pts.reshape(-1, 3))
    e = proj.e.reshape(len(k), m + 1)
    face = proj.face.reshape(len(k), m + 1)
    contact = np.stack([ca[0][k], cb[0][k]])
    facing = np.einsum("kmc,kc->km", proj.n.reshape(len(k), m + 1, 3), na[k]) > math.cos(math.radians(30))
    on = (
        ((face == contact[0][:, None]) | (face == contact[1][:, None]))
        & facing
        & (proj.support.reshape(len(k), m + 1) == FACE)
    )
    # a contact on an edge (the tool resting on a rim) makes no scallop either, as in _scallop
    inside = (ca[1][k] == FACE) & (cb[1][k] == FACE)
    h[k] = np.where(inside, np.max(np.where(on, e, 0.0), axis=1), np.nan)
    return h


def _wall_offsets(part: NominalPart, p: GenerateParams, axis: int) -> np.ndarray:
    """Where a ball touches a vertical wall facing along `axis` (0: x, 1: y): planes facing
    +-axis, and vertical cylinders at their extremes along it. A pass along such a wall at
    any other position leaves material at its foot however fine the step; across one, the
    drop-cutter jumps there; and between two walls 2R apart (the features' clearance) it is
    the only position where the ball gets down. The values are not rounded: a ball off by
    5e-10 towards a wall would rest on its top edge (its rise sqrt(2 R 5e-10) is over GRAZE).
    A tapered ball or a drill gets nearest a wall of height H where its tip is at the wall's
    foot and its cone at the wall's top, h⁻¹(H) from it (its rim, past the flutes)."""
    fs = part.projector.fs
    out = []
    R, conic = p.tool_radius, _conic(p)
    for f in range(fs.n_faces):
        Z = fs.frame[f, 3]
        if conic is not None:
            R = profile_radius(conic, float(fs.box[f, 5] - fs.box[f, 2]))
        if fs.kind[f] == PLANE and abs(abs(Z[axis]) - 1) < 1e-9:
            out.append(fs.frame[f, 0, axis] + fs.sgn[f] * Z[axis] * R)
        elif fs.kind[f] == CYLINDER and abs(abs(Z[2]) - 1) < 1e-9:
            r = fs.prm[f, 0] + fs.sgn[f] * R
            if r > 0:
                out.extend([fs.frame[f, 0, axis] - r, fs.frame[f, 0, axis] + r])
    v = np.sort(np.asarray(out, float))
    if len(v):
        v = v[np.concatenate([[True], np.diff(v) > 1e-9])]  # one of each: either is as exact
    return v


def _conic(p: GenerateParams) -> Tool | None:
    """The tool when it is a tapered ball or a drill (its profile sets its step-over and where
    it meets walls), else None."""
    return tool_of(p) if p.tool_shape in ("tapered", "drill") else None


def _pass_ys(part, p: GenerateParams, limits: GenerateLimits, dropper, x0, x1, y0, y1):
    """The passes' y: every flat step-over, or fitted pass by pass (curvature-aware), and in
    both cases the passes along walls parallel to them."""
    R, hc = p.tool_radius, p.scallop
    # the fitted step-over reads a ball's scallop between passes; another tool takes the flat one
    # the fitted step-over reads the cusp between passes: a ball's from its circles, a
    # bull-nose's from the two swept tools. A flat end stays at the flat step-over: on a plane it
    # leaves no cusp, and on a slope a sawtooth that no practical step-over brings under hc
    # a tapered ball or a drill: the flat step-over of its profile (its cone's cusp on steep
    # ground is not fitted)
    fitted = p.step_over is None and p.curvature_aware and p.tool_shape in ("ball", "bull")
    r = {"ball": R, "flat": 0.0}.get(p.tool_shape, p.corner_radius)
    conic = _conic(p)
    s_flat = p.step_over or (profile_step_over(conic, hc) if conic else flat_step_over(R, hc, r))
    # the smallest step: a quarter of the flat one (a ball), of a ball of the corner radius (a
    # bull-nose: where its corner does the cutting, on a slope); the largest, four times the
    # flat one within the tool's diameter (where its neighbour's envelope still meets)
    s_min = s_flat if p.tool_shape == "ball" else flat_step_over(r, hc)
    passes = (y1 - y0) / (s_min * STEP_RANGE[0] if fitted else s_flat)
    if passes > limits.max_passes:
        raise ParameterError(
            "step_over" if p.step_over else "scallop",
            f"the window would need up to {passes:,.0f} passes (over {limits.max_passes:,}): a larger "
            f"{'step-over' if p.step_over else 'scallop height'} or a smaller window",
        )
    critical = _wall_offsets(part, p, 1)
    critical = critical[(critical > y0 + 1e-6) & (critical < y1 - 1e-6)]
    xs = np.linspace(x0, x1, max(2, int(math.ceil((x1 - x0) / BASE_SPACING)) + 1))
    wx = _wall_offsets(part, p, 0)
    xs = np.unique(
        np.concatenate(
            [
                xs,
                wx[(wx > x0) & (wx < x1)],
                [x0 + t * (x1 - x0) for t in _exact_fit_crossings(part, R, (x0, y0), (x1, y0)) if 0 < t < 1],
            ]
        )
    )
    lo, hi = (STEP_RANGE[0] * s_min, min(STEP_RANGE[1] * s_flat, 1.99 * R)) if fitted else (s_flat, s_flat)
    tool = tool_of(p)

    def row(y):
        """A pass's centre points and its drop (with, for a bull-nose, where its contacts lie:
        their faces and supports, projected once per pass rather than once per trial)."""
        d = dropper.drop(xs, np.full(len(xs), y))
        C = np.column_stack([xs, np.full(len(xs), y), d.z])
        return C, d, None if p.tool_shape == "ball" else _contacts(part.projector, d.P)

    def scallop(Ca, Cb, da, db, ca, cb):
        if p.tool_shape == "ball":
            return _scallop(part.projector, Ca, Cb, da.P, db.P, da.kind, db.kind)
        return _tool_scallop(part.projector, tool, Ca, Cb, da.P, db.P, da.n, db.n, ca, cb)

    ys = [y0]
    Ca, da, ca = row(y0) if fitted else (None, None, None)
    step = s_flat
    target = 0.95 * hc
    while ys[-1] < y1 - 1e-9:
        y = ys[-1]
        nxt = critical[critical > y + 1e-6]
        cap = min(y1 - y, (nxt[0] - y) if len(nxt) else math.inf)
        worst = hc
        for _ in range(8):
            step = min(max(step, lo), hi, cap)
            if not fitted:
                break
            Cb, db, cb = row(y + step)
            with np.errstate(invalid="ignore", divide="ignore"):
                h = scallop(Ca, Cb, da, db, ca, cb)
            # where no one surface holds both contacts (an edge, a wall between), the flat
            # scallop of the step: the step only grows where every x allows it
            h = np.where(np.isnan(h), plane_scallop(R, step, r), h)
            worst = float(np.max(h))
            if worst > hc and step > lo * 1.0001:
                step *= max(0.3, 0.98 * math.sqrt(target / worst))
                continue
            break
        ys.append(y + step)
        if fitted:
            Ca, da, ca = Cb, db, cb
            if worst < 0.7 * hc:
                step = step * min(1.5, math.sqrt(target / max(worst, 1e-12)))
        if step >= cap - 1e-12:
            step = max(step, s_flat)  # a pass put on a wall: the next step starts afresh
    return np.asarray(ys)


def drop_cutter_zigzag(
    part: NominalPart, p: GenerateParams, limits: GenerateLimits = GenerateLimits(), progress=None
) -> Toolpath:
    """Technique a over the window (the part's extent by default); `progress(fraction, stage)`
    per pass."""
    R = p.tool_radius
    # a ball's own drop-cutter, or another tool's (kernels.tool_drop, kernels.cone_drop)
    dropper = part.dropper(R) if p.tool_shape == "ball" else part.tool_dropper(tool_of(p))
    # by default the part's extent grown by 0.7 of the tool's radius (a tapered ball's or a
    # drill's at the end of its flutes): the ball rolls over the outer edges (and, within R
    # of the corners, over the corner vertices) and reaches every point of the top
    conic = _conic(p)
    m = OVERRUN * (conic.rho_max if conic else R)
    x0, y0, x1, y1 = p.window or (part.box[0] - m, part.box[1] - m, part.box[3] + m, part.box[4] + m)
    ys = _pass_ys(part, p, limits, dropper, x0, x1, y0, y1)
    wx = _wall_offsets(part, p, 0)
    tx = (wx[(wx > x0) & (wx < x1)] - x0) / (x1 - x0)
    chunks = []
    last = None
    for k, y in enumerate(ys):
        if progress is not None:
            progress(k / len(ys), f"pass {k + 1} of {len(ys)}")
        a, b = ((x0, y), (x1, y)) if k % 2 == 0 else ((x1, y), (x0, y))
        extra_t = np.concatenate([tx if k % 2 == 0 else 1 - tx, _exact_fit_crossings(part, R, a, b)])
        line = _Line(dropper, a, b, p.chordal / 2, extra_t)
        line.refine()
        pts = line.points()
        if last is not None:
            # the link from the previous pass's end, along y at the window's side
            link = _Line(dropper, last[:2], pts[0, :2], p.chordal / 2)
            link.refine()
            chunks.append(link.points()[1:-1])
        chunks.append(pts)
        last = pts[-1]
        if sum(len(c) for c in chunks) > limits.max_cl_points:
            raise ParameterError(
                "chordal", f"the path would exceed {limits.max_cl_points:,} CL points: loosen the tolerances"
            )
    pts, rapid = lifted_over_gaps(np.vstack(chunks), part.box[5] + m + SAFE_CLEARANCE)
    if len(pts) < 2:
        raise ParameterError("window", "the tool touches no face of the part in the window")
    return to_toolpath(pts, rapid, p, "millcert.technique_a")


def lifted_over_gaps(pts: np.ndarray, safe_z: float) -> tuple[np.ndarray, np.ndarray]:
    """The CL points where the tool touches the part (a drop-cutter's NaN is where it touches
    nothing: over a through hole, past a part's outline), and where it does not, a lift to
    safe_z, a rapid across and a feed down to the next point it touches: never a straight feed
    through what lies between. (points, rapid flags: a point reached by a rapid move)."""
    on = np.isfinite(pts[:, 2])
    if on.all():
        return pts, np.zeros(len(pts), bool)
    out: list[np.ndarray] = []
    rapid: list[np.ndarray] = []
    runs = np.split(np.arange(len(pts)), np.nonzero(np.diff(on.astype(np.int8)))[0] + 1)
    for run in (r for r in runs if on[r[0]]):
        if out:
            last, first = out[-1][-1], pts[run[0]]
            out.append(np.array([[last[0], last[1], safe_z], [first[0], first[1], safe_z]]))
            rapid.append(np.ones(2, bool))
        out.append(pts[run])
        rapid.append(np.zeros(len(run), bool))
    if not out:
        return np.zeros((0, 3)), np.zeros(0, bool)
    return np.vstack(out), np.concatenate(rapid)


def zigzag(
    part: NominalPart,
    tool_radius: float,
    step_over: float,
    spacing: float,
    window: tuple[float, float, float, float] | None = None,
    offset: float = 0.0,
    reference: Reference = "center",
) -> Toolpath:
    """A plain zig-zag of uniform spacing (no refinement): passes along X every `step_over`
    in Y, CL points every `spacing` along X from the exact drop-cutter; `offset` moves the
    whole path along Z (a test's deliberate error)."""
    x0, y0, x1, y1 = window or (part.box[0], part.box[1], part.box[3], part.box[4])
    nx = int(math.floor((x1 - x0) / spacing + 1e-9)) + 1
    ny = int(math.floor((y1 - y0) / step_over + 1e-9)) + 1
    xs = x0 + spacing * np.arange(nx)
    ys = y0 + step_over * np.arange(ny)
    X = np.tile(xs, ny).reshape(ny, nx)
    X[1::2] = X[1::2, ::-1]
    Y = np.repeat(ys, nx).reshape(ny, nx)
    Z = part.drop(X.ravel(), Y.ravel(), tool_radius).reshape(ny, nx) + offset
    pts, rapid = lifted_over_gaps(np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]),
                                  part.box[5] + tool_radius + SAFE_CLEARANCE + offset)  # fmt: skip
    params = GenerateParams(tool_radius=tool_radius, reference=reference)
    return to_toolpath(pts, rapid, params, "millcert.zigzag")
