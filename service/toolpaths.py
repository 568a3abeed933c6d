"""Reference toolpaths against the exact faces.

`drop_cutter` lowers a ball of radius R along vertical lines until it touches the nominal
solid (inverse offset): sphere tracing on the exact signed distance d of the ball centre —
the centre can always descend by d - R without touching, so the iteration converges onto the
first contact from above and never enters the solid. `zigzag` lays parallel passes along X
(planes parallel to xOz, step along Y, as in the paper's experiment).
"""
from __future__ import annotations

import math

import numpy as np

from service.check import NominalPart
from service.toolpath import Toolpath

CONTACT_TOL = 1e-9  # mm: the ball is touching when d - R is below this
PROBE = 1e-3  # mm: below this clearance the ball is probed lower instead of traced
MAX_STEPS = 100_000  # descent by PROBE at worst: (part height + 3R) / PROBE


def drop_cutter(part: NominalPart, xs: np.ndarray, ys: np.ndarray, tool_radius: float, z_start: float | None = None) -> np.ndarray:
    """Ball-centre heights (n,) touching the part from above at (xs, ys); NaN where the
    ball meets nothing down to 2R below the part's lowest point.

    Sphere tracing: from a free centre with clearance g = d - R the ball descends by g
    safely. Near a grazing contact (a wall or an edge about R away: the 2R slot) g shrinks
    without bound, so once g < PROBE the ball is tried PROBE lower instead and, where it is
    no longer free, the contact is bisected. A probe can skip only an obstacle that stays
    inside the ball for less than PROBE of descent: a penetration below PROBE^2 / 8R.
    """
    xs, ys = np.asarray(xs, float).ravel(), np.asarray(ys, float).ravel()
    R = float(tool_radius)
    top = part.box[5] + R + 1.0 if z_start is None else z_start
    floor = part.box[2] - 2 * R
    z = np.full(len(xs), top)

    def gap(idx, zz):
        return part.projector.project(np.column_stack([xs[idx], ys[idx], zz])).e - R

    active = np.arange(len(xs))
    contact = []
    for _ in range(MAX_STEPS):
        if not len(active):
            break
        g = gap(active, z[active])
        fast = g >= PROBE
        z[active[fast]] -= g[fast]
        slow = active[~fast]
        if len(slow):
            free = gap(slow, z[slow] - PROBE) >= -CONTACT_TOL
            z[slow[free]] -= PROBE
            contact.append(slow[~free])
        keep = (fast | np.isin(active, slow[free] if len(slow) else [])) & (z[active] >= floor)
        active = active[keep]
    idx = np.concatenate(contact) if contact else np.empty(0, np.int64)
    lo, hi = z[idx] - PROBE, z[idx].copy()
    for _ in range(48):  # PROBE / 2^48 ~ 4e-19 mm
        mid = (lo + hi) / 2
        free = gap(idx, mid) >= -CONTACT_TOL
        hi = np.where(free, mid, hi)
        lo = np.where(free, lo, mid)
    out = np.full(len(xs), np.nan)
    out[idx] = hi
    return out


def zigzag(part: NominalPart, tool_radius: float, step_over: float, spacing: float,
           window: tuple[float, float, float, float] | None = None, offset: float = 0.0,
           reference: str = "center") -> Toolpath:
    """Zig-zag finishing path: passes along X every `step_over` in Y, CL points every
    `spacing` along X, from a drop-cutter against the exact part. `offset` lowers (< 0) or
    raises the whole path along Z. Window (x0, y0, x1, y1) defaults to the part's extent."""
    x0, y0, x1, y1 = window or (part.box[0], part.box[1], part.box[3], part.box[4])
    nx = int(math.floor((x1 - x0) / spacing + 1e-9)) + 1
    ny = int(math.floor((y1 - y0) / step_over + 1e-9)) + 1
    xs = x0 + spacing * np.arange(nx)
    ys = y0 + step_over * np.arange(ny)
    X = np.tile(xs, ny).reshape(ny, nx)
    X[1::2] = X[1::2, ::-1]  # zig-zag
    Y = np.repeat(ys, nx).reshape(ny, nx)
    Z = drop_cutter(part, X.ravel(), Y.ravel(), tool_radius).reshape(ny, nx) + offset
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    keep = np.isfinite(pts[:, 2])
    pts = pts[keep]
    n = len(pts)
    if reference == "tip":
        pts = pts - np.array([0.0, 0.0, tool_radius])
    brk = np.zeros(n, bool)
    return Toolpath(pts, np.zeros(n, bool), np.full(n, 1000.0), np.arange(1, n + 1), brk,
                    reference=reference, tool_radius=tool_radius, source_format="millcert.zigzag")
