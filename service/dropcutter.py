"""Drop-cutter: a ball of radius R lowered along vertical lines onto a solid (inverse offset),
on the exact signed distance of the projection kernel."""
from __future__ import annotations

import numpy as np

from service.projection import Projector

CONTACT_TOL = 1e-9  # mm: the ball is touching when d - R is below this
PROBE = 1e-3  # mm: below this clearance the ball is probed lower instead of traced
PROBE_MAX = 1e-2  # mm: the largest probe (a skipped grazing contact is below PROBE_MAX^2 / 8R)
REACH_PROBE_MAX = 0.5  # mm: largest probe of the reachability trace (see reachable_from_above)
MAX_STEPS = 100_000  # descent by PROBE at worst: (part height + 3R) / PROBE


def drop_cutter(projector: Projector, xs: np.ndarray, ys: np.ndarray, tool_radius: float, z_top: float,
                z_floor: float) -> np.ndarray:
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




def reachable_from_above(projector: Projector, centres: np.ndarray, tool_radius: float, z_top: float,
                         probe_max: float = REACH_PROBE_MAX) -> np.ndarray:
    """(n,) bool: a ball of radius R can come down vertically from z_top to each centre
    without entering the solid (the centres themselves being free).

    Traced upwards from the centre: with clearance g = d - R the interval [z - g, z + g] is
    free, so the ball climbs by g; in the open the clearance grows and a few steps reach
    z_top. Where g falls under PROBE (a wall about R away, the 2R slot) the ball is probed
    higher by a growing step (up to probe_max), as in `drop_cutter`; a probe that is not free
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
