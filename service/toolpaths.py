"""Reference toolpaths on the exact faces: the two CAM techniques the paper certified (§5).

Technique a — inverse offset (`drop_cutter_zigzag`): zig-zag passes parallel to xOz, each CL
point from the exact drop-cutter. The step-over comes from the scallop height hc: the flat
formula s = 2 sqrt(2 R hc - hc^2), or (curvature-aware, the default) a step fitted pass by
pass so that the cusp between the two balls, measured against the circle through the two
contact points with their normals, stays under hc. Along a pass the CL points are spaced by
the chordal deviation Mt: a base sampling is refined until the chord's midpoint is within
Mt/2 of the exact drop-cutter height, then decimated back to the fewest points whose chords
stay within Mt/2 of every sample. Where the drop-cutter height jumps (the ball leaving an
edge for the floor, the exact 2R slot), the path climbs or descends vertically on the low
side, where the ball is free.

Technique b — offset surfaces (`offset_surfaces`): CL = CC + R n sampled face by face on its
UV grid, with the parametric normal as the surface gives it (its side chosen once per
surface, as a CAM user picks it) and no interference check. Its classic failures show: the
butterfly's second triangle, where the parametric normal points down, and every concave
place tighter than R and every foot of a wall, where the ball enters the neighbouring faces.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cad.faces import CYLINDER, NURBS, PLANE
from service.check import NominalPart
from service.errors import ParameterError
from service.kernels.drop import EXACT_FIT, P_FACE
from service.kernels.paths import decimate, sample_faces
from service.toolpath import REFERENCES, Toolpath

TECHNIQUES = ("a", "b")
BASE_SPACING = 0.25  # mm: first sampling along a pass, before refinement and decimation
MIN_INTERVAL = 1e-3  # mm: a chord still failing at this length spans a jump of the height
MAX_REFINE = 12  # halvings of BASE_SPACING at most
STEP_RANGE = (0.25, 4.0)  # the curvature-aware step-over within these multiples of the flat one
SAFE_CLEARANCE = 5.0  # mm above the part's top (+ R) for the moves between faces (technique b)
MAX_CL_POINTS = 4_000_000
MAX_PASSES = 4000  # technique a: passes at the smallest step-over (hc near 0 would never end)
MAX_CC_SAMPLES = 20_000_000  # technique b: UV samples over all faces
CACHE_FILES = 200  # toolpath files kept by toolpath_file
WALL_NZ = 0.01  # technique b machines a face where its outward normal's z is at least this
OVERRUN = 0.7  # passes run this many R past the part's extent (0.7 sqrt 2 < 1: the corners too)


def flat_step_over(tool_radius: float, scallop: float) -> float:
    """Step-over leaving a scallop of height hc between passes on a plane."""
    return 2.0 * math.sqrt(2.0 * tool_radius * scallop - scallop * scallop)


@dataclass(frozen=True)
class GenerateParams:
    """What a generator needs: the technique, the tool, the tolerances Mt (chordal) and hc
    (scallop) in mm, the CL reference written out, and options."""

    technique: str = "a"
    tool_radius: float = 5.0
    chordal: float = 0.01
    scallop: float = 0.01
    reference: str = "center"
    curvature_aware: bool = True
    step_over: float | None = None  # a fixed step-over (mm) instead of one from hc
    feed: float = 1000.0
    window: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.technique not in TECHNIQUES:
            raise ParameterError("technique", f"must be one of {', '.join(TECHNIQUES)}, got {self.technique!r}")
        if self.reference not in REFERENCES:
            raise ParameterError("reference", f"must be one of {', '.join(REFERENCES)}, got {self.reference!r}")
        for name in ("tool_radius", "chordal", "scallop", "feed"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(name, f"must be a positive number of mm, got {v!r}")
        if self.scallop >= self.tool_radius:
            raise ParameterError("scallop", "must be below the tool radius")
        if self.step_over is not None and not (math.isfinite(self.step_over) and 0.001 <= self.step_over <= 2 * self.tool_radius):
            raise ParameterError("step_over", f"must lie in [0.001, 2R] mm, got {self.step_over!r}")
        if self.window is not None:
            x0, y0, x1, y1 = self.window
            if not (x1 > x0 and y1 > y0):
                raise ParameterError("window", "must be (x0, y0, x1, y1) with x1 > x0 and y1 > y0")


def generate(part: NominalPart, params: GenerateParams) -> Toolpath:
    if params.technique == "a":
        return drop_cutter_zigzag(part, params)
    return offset_surfaces(part, params)


# ---------------------------------------------------------------------------- technique a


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
    ok = ((ka == P_FACE) & (kb == P_FACE) & (hh > 1e-6 * R * R) & (L > 1e-9) & (np.abs(slope) < 2.75)
          & (np.sum(na * nb, axis=1) > math.cos(math.radians(30))))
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


def _wall_offsets(part: NominalPart, R: float, axis: int) -> np.ndarray:
    """Where a ball touches a vertical wall facing along `axis` (0: x, 1: y): planes facing
    +-axis, and vertical cylinders at their extremes along it. A pass along such a wall at
    any other position leaves material at its foot however fine the step; across one, the
    drop-cutter jumps there; and between two walls 2R apart (the features' clearance) it is
    the only position where the ball gets down. The values are not rounded: a ball off by
    5e-10 towards a wall would rest on its top edge (its rise sqrt(2 R 5e-10) is over GRAZE)."""
    fs = part.projector.fs
    out = []
    for f in range(fs.n_faces):
        Z = fs.frame[f, 3]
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


def _pass_ys(part, p: GenerateParams, dropper, x0, x1, y0, y1):
    """The passes' y: every flat step-over, or fitted pass by pass (curvature-aware), and in
    both cases the passes along walls parallel to them."""
    R, hc = p.tool_radius, p.scallop
    s_flat = p.step_over or flat_step_over(R, hc)
    passes = (y1 - y0) / (s_flat * (STEP_RANGE[0] if p.step_over is None and p.curvature_aware else 1.0))
    if passes > MAX_PASSES:
        raise ParameterError("step_over" if p.step_over else "scallop",
                             f"the window would need up to {passes:,.0f} passes (over {MAX_PASSES:,}): a larger "
                             f"{'step-over' if p.step_over else 'scallop height'} or a smaller window")
    critical = _wall_offsets(part, R, 1)
    critical = critical[(critical > y0 + 1e-6) & (critical < y1 - 1e-6)]
    fitted = p.step_over is None and p.curvature_aware
    xs = np.linspace(x0, x1, max(2, int(math.ceil((x1 - x0) / BASE_SPACING)) + 1))
    wx = _wall_offsets(part, R, 0)
    xs = np.unique(np.concatenate([xs, wx[(wx > x0) & (wx < x1)],
                                   [x0 + t * (x1 - x0) for t in _exact_fit_crossings(part, R, (x0, y0), (x1, y0)) if 0 < t < 1]]))
    lo, hi = (STEP_RANGE[0] * s_flat, STEP_RANGE[1] * s_flat) if fitted else (s_flat, s_flat)

    def row(y):
        d = dropper.drop(xs, np.full(len(xs), y))
        return np.column_stack([xs, np.full(len(xs), y), d.z]), d.P, d.kind

    ys = [y0]
    Ca, Pa, ka = row(y0) if fitted else (None, None, None)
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
            Cb, Pb, kb = row(y + step)
            with np.errstate(invalid="ignore", divide="ignore"):
                h = _scallop(part.projector, Ca, Cb, Pa, Pb, ka, kb)
            # where no one surface holds both contacts (an edge, a wall between), the flat
            # scallop of the step: the step only grows where every x allows it
            h = np.where(np.isnan(h), R - math.sqrt(max(R * R - step * step / 4, 0.0)), h)
            worst = float(np.max(h))
            if worst > hc and step > lo * 1.0001:
                step *= max(0.3, 0.98 * math.sqrt(target / worst))
                continue
            break
        ys.append(y + step)
        if fitted:
            Ca, Pa, ka = Cb, Pb, kb
            if worst < 0.7 * hc:
                step = step * min(1.5, math.sqrt(target / max(worst, 1e-12)))
        if step >= cap - 1e-12:
            step = max(step, s_flat)  # a pass put on a wall: the next step starts afresh
    return np.asarray(ys)


def drop_cutter_zigzag(part: NominalPart, p: GenerateParams) -> Toolpath:
    """Technique a over the window (the part's extent by default)."""
    R = p.tool_radius
    dropper = part.dropper(R)
    # by default the part's extent grown by 0.7 R: the ball rolls over the outer edges (and,
    # within R of the corners, over the corner vertices) and reaches every point of the top
    m = OVERRUN * R
    x0, y0, x1, y1 = p.window or (part.box[0] - m, part.box[1] - m, part.box[3] + m, part.box[4] + m)
    ys = _pass_ys(part, p, dropper, x0, x1, y0, y1)
    wx = _wall_offsets(part, R, 0)
    tx = (wx[(wx > x0) & (wx < x1)] - x0) / (x1 - x0)
    chunks = []
    last = None
    for k, y in enumerate(ys):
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
        if sum(len(c) for c in chunks) > MAX_CL_POINTS:
            raise ParameterError("chordal", f"the path would exceed {MAX_CL_POINTS:,} CL points: loosen the tolerances")
    pts = np.vstack(chunks)
    pts = pts[np.isfinite(pts[:, 2])]
    if len(pts) < 2:
        raise ParameterError("window", "the ball touches no face of the part in the window")
    return _toolpath(pts, np.zeros(len(pts), bool), p, "millcert.technique_a")


def _toolpath(pts, rapid, p: GenerateParams, fmt: str) -> Toolpath:
    n = len(pts)
    if p.reference == "tip":
        pts = pts - np.array([0.0, 0.0, p.tool_radius])
    feed = np.where(rapid, np.nan, p.feed)
    return Toolpath(pts, rapid, feed, np.arange(1, n + 1), np.zeros(n, bool), reference=p.reference,
                    tool_radius=p.tool_radius, source_format=fmt)


def zigzag(part: NominalPart, tool_radius: float, step_over: float, spacing: float,
           window: tuple[float, float, float, float] | None = None, offset: float = 0.0,
           reference: str = "center") -> Toolpath:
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
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    pts = pts[np.isfinite(pts[:, 2])]
    params = GenerateParams(tool_radius=tool_radius, reference=reference)
    return _toolpath(pts, np.zeros(len(pts), bool), params, "millcert.zigzag")


# ---------------------------------------------------------------------------- technique b


def _outward_signs(part: NominalPart) -> np.ndarray:
    """Per face, +1/-1: the outward normal = sign * (Su x Sv) of the surface as OpenCascade
    parametrises it (`face_point`'s normal). fs.sgn is that sign for the kernels' own
    formulas, which take canonical frames as right-handed; a left-handed (indirect) frame
    flips Su x Sv between the two."""
    fs = part.projector.fs
    X, Y, Z = fs.frame[:, 1], fs.frame[:, 2], fs.frame[:, 3]
    det = np.sign(np.einsum("ij,ij->i", np.cross(X, Y), Z))
    return np.where(fs.kind == NURBS, 1.0, np.where(det < 0, -1.0, 1.0)) * fs.sgn


def _surface_sides(part: NominalPart) -> np.ndarray:
    """Per face, the side (+1/-1) a CAM user would give its surface's parametric normal:
    the first face of each surface decides it (outward there), its other faces keep it."""
    fs = part.projector.fs
    side = _outward_signs(part)
    seen: dict[bytes, float] = {}
    for f in range(fs.n_faces):
        if fs.kind[f] != NURBS:
            continue
        sid = fs.surf_id[f]
        a, b = fs.ns_int[sid, 6], (fs.ns_int[sid + 1, 6] if sid + 1 < len(fs.ns_int) else len(fs.ns_poles))
        key = fs.ns_int[sid, :4].tobytes() + np.round(fs.ns_poles[a:b], 9).tobytes()
        if key in seen:
            side[f] = seen[key]
        else:
            seen[key] = side[f]
    return side


def offset_surfaces(part: NominalPart, p: GenerateParams) -> Toolpath:
    """Technique b: each face's UV grid, CC points inside the face, CL = CC + R n with n the
    parametric normal on its surface's side; passes along the face's longer parameter
    direction, zig-zag, with a retract between faces."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.gp import gp_Pnt, gp_Vec

    fs = part.projector.fs
    R = p.tool_radius
    side = _surface_sides(part)
    outward = _outward_signs(part)
    s_flat = p.step_over or flat_step_over(R, p.scallop)
    safe = part.box[5] + R + SAFE_CLEARANCE
    win = p.window
    fids, us, vs, lines = [], [], [], []
    line_id = 0
    total = 0
    for f in range(fs.n_faces):
        face = part.projector.faces[f]
        u0, u1, v0, v1 = fs.uv[f]
        ad = BRepAdaptor_Surface(face, True)
        # the face's size along u and v, and its outward normal, from a 5 x 5 sample
        P0, Du, Dv = gp_Pnt(), gp_Vec(), gp_Vec()
        lu = lv = 0.0
        up = False
        for uu in np.linspace(u0, u1, 5):
            for vv in np.linspace(v0, v1, 5):
                ad.D1(float(uu), float(vv), P0, Du, Dv)
                lu, lv = max(lu, Du.Magnitude()), max(lv, Dv.Magnitude())
                N = Du.Crossed(Dv)
                if N.Magnitude() > 1e-12 and outward[f] * N.Z() / N.Magnitude() >= WALL_NZ:
                    up = True
        if not up:
            continue  # faces turned down are not machined from above
        Lu, Lv = lu * (u1 - u0), lv * (v1 - v0)
        if Lu < 1e-9 or Lv < 1e-9:
            continue
        along_u = Lu >= Lv
        L_along, L_across = (Lu, Lv) if along_u else (Lv, Lu)
        # along a pass: chords within Mt on the face's smallest radius (planes: BASE_SPACING,
        # which finds their trims)
        rho = _face_min_radius(fs, f)
        spacing = BASE_SPACING if rho == math.inf else min(BASE_SPACING, 2 * math.sqrt(2 * rho * p.chordal - p.chordal ** 2))
        n_along = max(2, int(math.ceil(L_along / spacing)))
        n_across = max(1, int(math.ceil(L_across / s_flat)))
        total += (n_along + 1) * (n_across + 1)
        if total > MAX_CC_SAMPLES:
            raise ParameterError("scallop", f"the faces would need over {MAX_CC_SAMPLES:,} CC points: larger "
                                            "tolerances or a smaller window")
        ta = np.linspace(0, 1, n_along + 1)
        tc = np.linspace(0, 1, n_across + 1)
        for j, c in enumerate(tc):
            row = ta if j % 2 == 0 else ta[::-1]
            if along_u:
                uu, vv = u0 + row * (u1 - u0), np.full(len(row), v0 + c * (v1 - v0))
            else:
                uu, vv = np.full(len(row), u0 + c * (u1 - u0)), v0 + row * (v1 - v0)
            fids.append(np.full(len(row), f))
            us.append(uu)
            vs.append(vv)
            lines.append(np.full(len(row), line_id))
            line_id += 1
    fid = np.concatenate(fids).astype(np.int64)
    P, N, inside = sample_faces(fid, np.concatenate(us), np.concatenate(vs), fs.kind, fs.frame, fs.prm, fs.surf_id,
                                fs.ns_int, fs.ns_knots, fs.ns_poles, fs.uv, fs.seg, fs.band, *part.projector.raster)
    line = np.concatenate(lines)
    cl = P + R * side[fid, None] * N
    # CC points where the face is seen from above: vertical walls and faces turned down
    # are left to the passes of their neighbours, as a 3-axis offset method does
    ok = inside & (np.linalg.norm(N, axis=1) > 0) & (outward[fid] * N[:, 2] >= WALL_NZ)
    if win is not None:
        ok &= (P[:, 0] >= win[0]) & (P[:, 0] <= win[2]) & (P[:, 1] >= win[1]) & (P[:, 1] <= win[3])
    # cut each line into its runs of kept samples: a run is one pass
    pts, rapid = [], []
    prev_face = -1
    idx = np.nonzero(ok)[0]
    if not len(idx):
        raise ParameterError("window", "no face of the part lies in the window")
    if len(idx) > MAX_CL_POINTS:
        raise ParameterError("scallop", f"the path would exceed {MAX_CL_POINTS:,} CL points ({len(idx):,}): a larger "
                                        "scallop height or chordal deviation, or a smaller window")
    brk = np.ones(len(idx), bool)
    brk[1:] = (np.diff(idx) != 1) | (np.diff(line[idx]) != 0)
    starts = np.nonzero(brk)[0]
    ends = np.append(starts[1:], len(idx))
    last = None
    for s, e in zip(starts, ends):
        run = cl[idx[s:e]]
        f = fid[idx[s]]
        if last is None or f != prev_face or np.linalg.norm(run[0] - last) > 2 * s_flat + 1e-9:
            # retract: up to the safe height, across, down to the start (the plunge is fed)
            if last is not None:
                pts.append((last[0], last[1], safe)); rapid.append(True)
            pts.append((run[0, 0], run[0, 1], safe)); rapid.append(True)
        pts.extend(map(tuple, run)); rapid.extend([False] * len(run))
        last, prev_face = run[-1], f
    pts = np.asarray(pts, float)
    return _toolpath(pts, np.asarray(rapid, bool), p, "millcert.technique_b")


def _face_min_radius(fs, f) -> float:
    """Smallest radius of curvature of a canonical face (inf for a plane; NURBS: 1 mm, a
    conservative stand-in that makes its sampling fine)."""
    k = fs.kind[f]
    if k == PLANE:
        return math.inf
    if k in (1, 3):  # cylinder, sphere
        return float(fs.prm[f, 0])
    if k == 2:  # cone: its smallest radius within the face is at least ~1 mm here
        return max(1.0, float(fs.prm[f, 0]) * 0.1)
    if k == 4:
        return float(fs.prm[f, 1])
    return 1.0


# ---------------------------------------------------------------------------- files

_GENERATING = threading.Lock()
FORMATS = {"gcode": ("text/x-gcode", "nc"), "apt": ("text/plain", "aptsource"), "json": ("application/json", "json"),
           "csv": ("text/csv", "csv")}


def write(path: Toolpath, fmt: str) -> str:
    """The path in one of FORMATS, through the formats' writers."""
    from service.formats.apt import write_apt
    from service.formats.gcode import write_gcode
    from service.formats.points import write_csv, write_json

    if fmt not in FORMATS:
        raise ParameterError("format", f"must be one of {', '.join(FORMATS)}, got {fmt!r}")
    return {"gcode": write_gcode, "apt": write_apt, "json": write_json, "csv": write_csv}[fmt](path)


def toolpath_file(params: GenerateParams, fmt: str, part_tool_radius: float | None = None,
                  cache_dir: Path | None = None) -> tuple[bytes, int]:
    """(file bytes, CL points) of a reference toolpath on the test part of radius
    part_tool_radius (default the tool's), kept in cache_dir by a hash of its parameters
    (generation is deterministic: the same parameters give the same file)."""
    import dataclasses
    import hashlib
    import json

    from cad.testpart import TestPartParams
    from service import __version__
    from service.check import nominal_part

    if fmt not in FORMATS:
        raise ParameterError("format", f"must be one of {', '.join(FORMATS)}, got {fmt!r}")
    part_r = float(part_tool_radius or params.tool_radius)
    key = hashlib.sha256(json.dumps({"v": __version__, "params": dataclasses.asdict(params), "format": fmt,
                                     "part": part_r}, sort_keys=True).encode()).hexdigest()[:24]
    cached = cache_dir / f"{key}.{FORMATS[fmt][1]}" if cache_dir else None
    if cached and cached.exists():
        data = cached.read_bytes()
        return data, int(cached.with_suffix(".n").read_text())
    with _GENERATING:  # numba's parallel kernels are not to be entered from two threads at once
        path = generate(nominal_part(TestPartParams(part_r)), params)
    data = write(path, fmt).encode()
    if cached:
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_suffix(".tmp")
        tmp.write_bytes(data)
        cached.with_suffix(".n").write_text(str(len(path)))
        tmp.replace(cached)
        kept = sorted(cache_dir.glob("*.n"), key=lambda f: f.stat().st_mtime)
        for old in kept[:-CACHE_FILES]:
            for f in cache_dir.glob(old.stem + ".*"):
                f.unlink(missing_ok=True)
    return data, len(path)
