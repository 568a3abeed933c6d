"""Drop-cutter: a ball of radius R lowered along vertical lines onto a solid (inverse offset).

`DropCutter` is the fast path: the closed-form contacts of `service.geometry.kernels.ball_drop` against
the exact faces, edges and vertices, through an XY index. `drop_cutter_reference` and
`reachable_reference` are its slow, obviously correct twins: sphere tracing on the exact signed
distance of the projection kernel (itself twinned with OpenCascade), used by the tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cad.kinds import CYLINDER, E_LINE, EDGE, FACE, PLANE, VERTEX
from service.geometry.grid import xy_index
from service.geometry.kernels.ball_drop import blocked_many, drop_many
from service.geometry.kernels.ball_drop_faces import VERTICAL, offset_seeds
from service.geometry.kernels.data import Items
from service.geometry.projection import Projector

SETTLE_RANGE = 1e-5  # mm: bound on the height error of an ambiguous in-face answer (~1e-8)
SETTLE_TOL = 1e-11  # mm: clearance deficit that counts as entering the solid when settling
INDEX_CELL = 1.0  # mm: XY cell of the drop-cutter's index (a few candidates per cell)
MAX_INDEX_CELLS = 400_000


@dataclass
class Drop:
    """Per line: z (n,) ball-centre height, NaN where the ball meets nothing; kind (n,)
    what it touches (cad.kinds FACE/EDGE/VERTEX, -1 nothing) and index (n,) among the faces,
    edges or vertices; P (n, 3) the contact point; n (n, 3) the outward normal there, i.e.
    (C - P) / R (for R = 0, the face's)."""

    z: np.ndarray
    kind: np.ndarray
    index: np.ndarray
    P: np.ndarray
    n: np.ndarray


class DropCutter:
    """Drop-cutter of a ball of radius R (R = 0: the highest point of the solid on a
    vertical line) over the exact faces of a projector's solid."""

    def __init__(self, projector: Projector, tool_radius: float):
        self.projector = projector
        fs = self.fs = projector.fs
        R = self.R = float(tool_radius)
        types, idx, boxes = [], [], []
        for f in range(fs.n_faces):
            k, Zz = fs.kind[f], fs.frame[f, 3, 2]
            if k == PLANE and fs.sgn[f] * Zz <= 1e-12:
                continue  # faces down or vertical: never touched from above inside
            if k == CYLINDER and abs(Zz) >= VERTICAL:
                continue
            types.append(FACE)
            idx.append(f)
            boxes.append(fs.box[f])
        if R > 0:
            for e in range(len(fs.edge_kind)):
                if fs.edge_kind[e] == E_LINE:
                    d = fs.edge_geo[e, 3:6] - fs.edge_geo[e, :3]
                    L = np.linalg.norm(d)
                    if L < 1e-12 or abs(d[2]) >= VERTICAL * L:
                        continue  # a pole, or vertical: its upper vertex is touched first
                types.append(EDGE)
                idx.append(e)
                boxes.append(fs.edge_box[e])
            for v, p in enumerate(fs.vert_xyz):
                types.append(VERTEX)
                idx.append(v)
                boxes.append(np.concatenate([p, p]))
        all_boxes = np.asarray(boxes, float).reshape(-1, 6)
        order = np.argsort(-all_boxes[:, 5], kind="stable")  # highest box top first
        box = np.ascontiguousarray(all_boxes[order])
        seed_off = offset_seeds(R, fs.sgn, projector.nurbs) if len(fs.ns_int) else np.zeros((fs.n_faces, 0, 5))
        self.items = Items(np.asarray(types, np.int64)[order], np.asarray(idx, np.int64)[order], box, seed_off)
        # per cell the items in their order: highest first
        self.index = xy_index(box, R, R + 1.0, INDEX_CELL, MAX_INDEX_CELLS)
        p = projector
        self._args = (self.index, self.items, p.surf, p.trim, p.edges, p.nurbs)

    def surface(self, xs, ys):
        """R = 0 only: the highest point of the solid on each vertical line (NaN where it
        misses), the face there (-1) and its outward normal — the kernel's answer as it is
        (nothing to settle, no contact points kept)."""
        if self.R != 0:
            raise ValueError("surface() is the drop-cutter of R = 0")
        xs = np.ascontiguousarray(np.asarray(xs, float).ravel())
        ys = np.ascontiguousarray(np.asarray(ys, float).ravel())
        z, item, _, n, _ = drop_many(xs, ys, 0.0, *self._args)
        return z, np.where(item >= 0, self.items.idx[np.maximum(item, 0)], -1), n

    def drop(self, xs, ys) -> Drop:
        """The ball dropped over each (x, y): see `Drop`."""
        xs = np.ascontiguousarray(np.asarray(xs, float).ravel())
        ys = np.ascontiguousarray(np.asarray(ys, float).ravel())
        z, item, P, N, low = drop_many(xs, ys, self.R, *self._args)
        amb = np.nonzero(~np.isnan(low))[0]
        if len(amb) and self.R > 0:
            z[amb] = self._settle(xs[amb], ys[amb], z[amb], low[amb])
        hit = item >= 0
        kind = np.where(hit, self.items.type[np.maximum(item, 0)], -1)
        index = np.where(hit, self.items.idx[np.maximum(item, 0)], -1)
        return Drop(z, kind, index, P, N)

    def _settle(self, xs, ys, hi, low):
        """Heights whose contact is a face's foot within the sampling band of a curved trim:
        the exact height lies in [max(low, hi - SETTLE_RANGE), hi]; it is the root of the
        clearance e - R on the exact distance (the projection, finished by OpenCascade near
        such trims), by the Illinois method (a few evaluations)."""
        R = self.R
        lo = np.maximum(low, hi - SETTLE_RANGE)
        out = hi.copy()
        for i in range(len(xs)):

            def g(z, x=xs[i], y=ys[i]):
                return float(self.projector.project(np.array([[x, y, z]])).e[0]) - R

            a, b = lo[i], hi[i]
            ga, gb = g(a), g(b)
            if gb < -SETTLE_TOL:  # the kernel's ball is not free: trace it from its height
                out[i] = drop_cutter_reference(self.projector, xs[i : i + 1], ys[i : i + 1], R, b + R, b - 4 * R)[0]
                continue
            if ga >= -SETTLE_TOL:  # free down to the bracket's low end: the contact below
                out[i] = (
                    a
                    if a == low[i]
                    else drop_cutter_reference(
                        self.projector, xs[i : i + 1], ys[i : i + 1], R, a, low[i] if low[i] > -1e299 else a - 4 * R
                    )[0]
                )
                continue
            side = 0
            for _ in range(60):
                c = (a * gb - b * ga) / (gb - ga)
                gc = g(c)
                if abs(gc) <= SETTLE_TOL or b - a < SETTLE_TOL:
                    break
                if gc > 0:
                    b, gb = c, gc
                    if side == 1:
                        ga /= 2
                    side = 1
                else:
                    a, ga = c, gc
                    if side == -1:
                        gb /= 2
                    side = -1
            out[i] = max(c, a) if gc >= -SETTLE_TOL else b
        return out

    def blocked(self, centres, slack: float) -> np.ndarray:
        """(n,) bool: a ball dropped over each centre stops more than slack above it (the
        centre cannot be reached from above in 3 axes)."""
        c = np.ascontiguousarray(np.asarray(centres, float).reshape(-1, 3))
        return blocked_many(c, self.R, float(slack), *self._args)


CONTACT_TOL = 1e-9  # mm: the ball is touching when d - R is below this
PROBE = 1e-3  # mm: below this clearance the ball is probed lower instead of traced
PROBE_MAX = 1e-2  # mm: the largest probe (a skipped grazing contact is below PROBE_MAX^2 / 8R)
REACH_PROBE_MAX = 0.5  # mm: largest probe of the reachability trace (see reachable_reference)
MAX_STEPS = 100_000  # descent by PROBE at worst: (part height + 3R) / PROBE


def drop_cutter_reference(
    projector: Projector, xs: np.ndarray, ys: np.ndarray, tool_radius: float, z_top: float, z_floor: float
) -> np.ndarray:
    """Ball-centre heights (n,) touching the solid from above at (xs, ys), dropped from
    z_top; NaN where the ball meets nothing down to z_floor.

    Sphere tracing: from a free centre with clearance g = d - R the ball descends by g
    safely. Near a grazing contact (a wall or an edge about R away: the 2R slot) g shrinks
    without bound, so once g < PROBE the ball is tried a probe lower instead — the probe
    doubling after each free try, up to PROBE_MAX — and where it is no longer free, the
    contact is bisected. A probe h can skip only an obstacle that stays inside the ball for
    less than h of descent: a penetration below h^2 / 8R (2.5e-6 mm for R = 5).
    """
    xs, ys = np.asarray(xs, float).ravel(), np.asarray(ys, float).ravel()
    R = float(tool_radius)
    floor = z_floor
    z = np.full(len(xs), float(z_top))

    def gap(idx, zz):
        return projector.project(np.column_stack([xs[idx], ys[idx], zz])).e - R

    active = np.arange(len(xs))
    probe = np.full(len(xs), PROBE)
    contact, contact_h = [], []
    for _ in range(MAX_STEPS):
        if not len(active):
            break
        g = gap(active, z[active])
        fast = g >= PROBE
        z[active[fast]] -= g[fast]
        slow = active[~fast]
        if len(slow):
            h = probe[slow]
            free = gap(slow, z[slow] - h) >= -CONTACT_TOL
            z[slow[free]] -= h[free]
            probe[slow[free]] = np.minimum(2 * h[free], PROBE_MAX)
            contact.append(slow[~free])
            contact_h.append(h[~free])
        keep = (fast | np.isin(active, slow[free] if len(slow) else [])) & (z[active] >= floor)
        active = active[keep]
    idx = np.concatenate(contact) if contact else np.empty(0, np.int64)
    hs = np.concatenate(contact_h) if contact_h else np.empty(0)
    lo, hi = z[idx] - hs, z[idx].copy()
    for _ in range(52):  # PROBE_MAX / 2^52 ~ 2e-18 mm
        mid = (lo + hi) / 2
        free = gap(idx, mid) >= -CONTACT_TOL
        hi = np.where(free, mid, hi)
        lo = np.where(free, lo, mid)
    out = np.full(len(xs), np.nan)
    out[idx] = hi
    return out


def reachable_reference(
    projector: Projector, centres: np.ndarray, tool_radius: float, z_top: float, probe_max: float = REACH_PROBE_MAX
) -> np.ndarray:
    """(n,) bool: a ball of radius R can come down vertically from z_top to each centre
    without entering the solid (the centres themselves being free).

    Traced upwards from the centre: with clearance g = d - R the interval [z - g, z + g] is
    free, so the ball climbs by g; in the open the clearance grows and a few steps reach
    z_top. Where g falls under PROBE (a wall about R away, the 2R slot) the ball is probed
    higher by a growing step (up to probe_max), as in `drop_cutter_reference`; a probe that is not free
    is an obstacle above: the centre is blocked. An obstacle the probes could step over would
    graze the ball by less than probe_max^2 / 8R (6e-3 mm for R = 5): below any band, and the
    price of not climbing every wall in 0.01 mm steps."""
    c = np.asarray(centres, float).reshape(-1, 3)
    R = float(tool_radius)
    z = c[:, 2].copy()
    ok = np.zeros(len(c), bool)
    blocked = np.zeros(len(c), bool)
    probe = np.full(len(c), PROBE)
    active = np.arange(len(c))
    for _ in range(MAX_STEPS):
        if not len(active):
            break
        g = projector.project(np.column_stack([c[active, 0], c[active, 1], z[active]])).e - R
        bad = g < -CONTACT_TOL
        blocked[active[bad]] = True
        fast = (g >= PROBE) & ~bad
        z[active[fast]] += g[fast]
        slow = active[~fast & ~bad]
        if len(slow):
            h = probe[slow]
            gp = projector.project(np.column_stack([c[slow, 0], c[slow, 1], z[slow] + h])).e - R
            free = gp >= -CONTACT_TOL
            z[slow[free]] += h[free]
            probe[slow[free]] = np.minimum(2 * h[free], probe_max)
            blocked[slow[~free]] = True
        ok[active] = z[active] >= z_top
        active = active[~ok[active] & ~blocked[active]]
    return ok & ~blocked
