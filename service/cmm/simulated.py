"""The simulated deviation along a normal (paper §4.2, the CAM's share of a measured error):
where the line P + t·n, through a nominal point P along its outward normal n, meets the
surface the toolpath leaves — the boundary of the material that the swept balls did not
remove — computed exactly from the capsules (each segment swept by a ball of radius R)
instead of along the vertical as the Z-buffer does.

    P not in any capsule:  e_s = the least t > 0 at which the line enters one (excess), +inf
                           when none is met within `reach` (uncut there)
    P in a capsule:        e_s = −(the least s > 0 at which P − s·n is in none) (a gouge),
                           −inf when deeper than `reach`

`simulated_deviation` finds the intervals of t inside each capsule in closed form (a
quadratic for the cylinder, one for each end ball) and merges them; its slow twin
`simulated_deviation_reference` bisects membership sampled along the line.
"""

from __future__ import annotations

import numpy as np

REACH = 5.0  # mm: how far along the line the machined surface is looked for


def _ball(o: np.ndarray, u: np.ndarray, c: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """t interval (lo, hi; lo > hi when empty) of o + t u inside the balls of centres c (m, 3)."""
    w = o - c
    b = w @ u
    disc = b * b - ((w * w).sum(axis=1) - r * r)
    s = np.sqrt(np.maximum(disc, 0.0))
    lo, hi = -b - s, -b + s
    empty = disc < 0
    lo[empty], hi[empty] = 1.0, -1.0
    return lo, hi


def _cylinder(o: np.ndarray, u: np.ndarray, a: np.ndarray, b: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """t interval of o + t u inside the finite cylinders of axes a→b (m, 3), radius r: the
    quadratic across the axis, clipped to the slab between the end planes."""
    ab = b - a
    L2 = (ab * ab).sum(axis=1)
    L2s = np.where(L2 > 0, L2, 1.0)
    w = o - a
    wd, ud = (w * ab).sum(axis=1), ab @ u
    wu = w - (wd / L2s)[:, None] * ab  # w and u across the axis
    uu = u - (ud / L2s)[:, None] * ab
    A = (uu * uu).sum(axis=1)
    B = (wu * uu).sum(axis=1)
    C = (wu * wu).sum(axis=1) - r * r
    # across: all t when the line runs along the axis inside, else the quadratic's roots
    par = A < 1e-14
    disc = B * B - A * C
    s = np.sqrt(np.maximum(disc, 0.0))
    As = np.where(par, 1.0, A)
    lo = np.where(par, np.where(C <= 0, -np.inf, 1.0), (-B - s) / As)
    hi = np.where(par, np.where(C <= 0, np.inf, -1.0), (-B + s) / As)
    miss = ~par & (disc < 0)
    lo[miss], hi[miss] = 1.0, -1.0
    # along: 0 <= (o + t u − a)·ab <= L²
    inside_slab = (wd >= 0) & (wd <= L2)
    flat = np.abs(ud) <= 1e-15
    uds = np.where(flat, 1.0, ud)
    s0, s1 = -wd / uds, (L2 - wd) / uds
    slab_lo = np.where(flat, np.where(inside_slab, -np.inf, np.inf), np.minimum(s0, s1))
    slab_hi = np.where(flat, np.where(inside_slab, np.inf, -np.inf), np.maximum(s0, s1))
    lo, hi = np.maximum(lo, slab_lo), np.minimum(hi, slab_hi)
    degenerate = L2 <= 0  # a zero-length segment: its end balls are the capsule
    lo[degenerate], hi[degenerate] = 1.0, -1.0
    return lo, hi


def _intervals(o: np.ndarray, u: np.ndarray, a: np.ndarray, b: np.ndarray, r: float) -> np.ndarray:
    """(k, 2) intervals of t where o + t u is inside the capsules a→b (those not empty)."""
    parts = [_ball(o, u, a, r), _ball(o, u, b, r), _cylinder(o, u, a, b, r)]
    lo = np.concatenate([p[0] for p in parts])
    hi = np.concatenate([p[1] for p in parts])
    keep = lo <= hi
    return np.column_stack([lo[keep], hi[keep]])


def _surface(iv: np.ndarray, reach: float) -> float:
    """e_s from the intervals along one line (module docstring)."""
    if not len(iv):
        return np.inf
    iv = iv[np.argsort(iv[:, 0])]
    inside = (iv[:, 0] <= 0.0) & (iv[:, 1] >= 0.0)
    if not inside.any():
        after = iv[iv[:, 0] > 0.0, 0]
        return float(after.min()) if len(after) and after.min() <= reach else np.inf
    # P is cut: go down (−t) through the union of the intervals that reach below 0
    down = -iv[:, ::-1]  # intervals of s = −t
    down = down[np.argsort(down[:, 0])]
    s_end = 0.0
    for lo, hi in down:
        if lo <= s_end + 1e-15:
            s_end = max(s_end, hi)
        elif lo > s_end:
            break
    return -s_end if s_end <= reach else -np.inf


def simulated_deviation(
    P: np.ndarray, n: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float, reach: float = REACH
) -> np.ndarray:
    """e_s (k,) for nominal points P (k, 3) with unit normals n, the toolpath's ball centres
    a → b (m, 3) per segment and the ball radius."""
    out = np.full(len(P), np.inf)
    lo = np.minimum(a, b) - radius
    hi = np.maximum(a, b) + radius
    for k in range(len(P)):
        box_lo = np.minimum(P[k] - reach * n[k], P[k] + reach * n[k])
        box_hi = np.maximum(P[k] - reach * n[k], P[k] + reach * n[k])
        near = np.nonzero(np.all(hi >= box_lo, axis=1) & np.all(lo <= box_hi, axis=1))[0]
        if len(near):
            out[k] = _surface(_intervals(P[k], n[k], a[near], b[near], radius), reach)
    return out


def simulated_deviation_reference(
    P: np.ndarray, n: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float, reach: float = REACH, samples: int = 4001
) -> np.ndarray:
    """The slow twin: membership (distance to a segment ≤ R) sampled along the line, the
    change of state found by bisection to 1e-12 mm."""

    def inside(x: np.ndarray) -> bool:
        ab = b - a
        L2 = np.maximum((ab * ab).sum(axis=1), 1e-300)
        t = np.clip(((x - a) * ab).sum(axis=1) / L2, 0.0, 1.0)
        d2 = ((a + t[:, None] * ab - x) ** 2).sum(axis=1)
        return bool((d2 <= radius * radius).any())

    def crossing(p: np.ndarray, u: np.ndarray, t0: float, t1: float) -> float:
        s0 = inside(p + t0 * u)
        for _ in range(80):
            mid = 0.5 * (t0 + t1)
            if inside(p + mid * u) == s0:
                t0 = mid
            else:
                t1 = mid
        return 0.5 * (t0 + t1)

    out = np.full(len(P), np.inf)
    ts = np.linspace(0.0, reach, samples)
    for k in range(len(P)):
        p, u = P[k], n[k]
        if not inside(p):
            for t0, t1 in zip(ts[:-1], ts[1:], strict=True):
                if inside(p + t1 * u):
                    out[k] = crossing(p, u, t0, t1)
                    break
        else:
            out[k] = -np.inf
            for t0, t1 in zip(ts[:-1], ts[1:], strict=True):
                if not inside(p - t1 * u):
                    out[k] = -crossing(p, -u, t0, t1)
                    break
    return out
