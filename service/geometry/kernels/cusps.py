"""Where the envelopes of two neighbouring passes meet (the cusp the scallop height is
measured at) and the envelope between them, for any cutter: what technique a's step-over is
fitted with (service.toolpath.generate.drop_zigzag), numba kernels and their slow twin."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cad.kinds import T_REACH
from service.geometry.kernels.cutters import tool_low, tool_low_reference


@njit(cache=True)
def _row_low(x, y, xs, yr, z, i0, i1, tool):
    """Lowest z on the vertical line (x, y) of the tool swept along a pass's segments i0..i1-1
    (tips (xs[i], yr, z[i]); a segment with an end off the part, z NaN, is no move), nearest
    segments first so that each later one is pruned by what is reached."""
    best = np.inf
    c = min(max(i0, int(np.searchsorted(xs, x)) - 1), i1 - 1)
    for m in range(2 * (i1 - i0)):
        i = c + (m + 1) // 2 if m % 2 else c - m // 2  # c, c + 1, c - 1, c + 2, …
        if i < i0 or i >= i1:
            continue
        if z[i] == z[i] and z[i + 1] == z[i + 1]:
            best = min(best, tool_low(x, y, xs[i], yr, z[i], xs[i + 1], yr, z[i + 1], tool, best))
    return best


@njit(cache=True)
def _reach_of(xs, x, reach):
    """The segments of a pass sampled at xs (sorted) that can reach the line at x."""
    n = len(xs)
    return max(0, int(np.searchsorted(xs, x - reach)) - 1), min(n - 1, int(np.searchsorted(xs, x + reach)))


@njit(parallel=True, cache=True)
def cusps(xs, ya, za, yb, zb, tool, X, lo, hi):
    """Where the envelopes of two passes along x meet (tips (xs, ya, za) and (xs, yb, zb);
    NaN off the part): for each k, on the vertical plane x = X[k], the point between
    y = lo[k] and hi[k] (the two passes' contacts there) where pass a's envelope ea(y) and
    pass b's eb(y) cross: (n, 2) its y and z (the lower envelope min(ea, eb) is highest there
    when each tool's envelope is the lower one at its own contact); NaN where either is out
    of reach.

    At y = lo, ea is at the part (a's contact) and eb not below it (b does not enter the
    part), so ea − eb ≤ 0; at hi, ≥ 0 likewise: the bracket always holds a sign change, and
    regula falsi (Illinois) on it, bisecting while an end is infinite, keeps it to 1e-12 mm."""
    n = len(X)
    out = np.full((n, 2), np.nan)
    reach = tool[T_REACH]
    for k in prange(n):
        x, y0, y1 = X[k], lo[k], hi[k]
        if not (x == x and y0 == y0 and y1 == y1 and y0 <= y1):
            continue
        i0, i1 = _reach_of(xs, x, reach)
        ea_lo = _row_low(x, y0, xs, ya, za, i0, i1, tool)
        eb_lo = _row_low(x, y0, xs, yb, zb, i0, i1, tool)
        ea_hi = _row_low(x, y1, xs, ya, za, i0, i1, tool)
        eb_hi = _row_low(x, y1, xs, yb, zb, i0, i1, tool)
        g_lo, g_hi = ea_lo - eb_lo, ea_hi - eb_hi
        if not (g_lo == g_lo and g_hi == g_hi):
            continue  # neither tool reaches an end
        if g_hi <= 0.0 or g_lo >= 0.0:
            # one pass's envelope at or below the other's all the way: the far end's height
            y, z = (y1, ea_hi) if g_hi <= 0.0 else (y0, eb_lo)
            if z < np.inf:
                out[k, 0], out[k, 1] = y, z
            continue
        side = 0
        for _ in range(200):
            if y1 - y0 <= 1e-12 * (1.0 + abs(y1)):
                break
            if g_lo > -np.inf and g_hi < np.inf:
                y = y0 - g_lo * (y1 - y0) / (g_hi - g_lo)
                if not (y0 < y < y1):
                    y = 0.5 * (y0 + y1)
            else:
                y = 0.5 * (y0 + y1)
            ea = _row_low(x, y, xs, ya, za, i0, i1, tool)
            eb = _row_low(x, y, xs, yb, zb, i0, i1, tool)
            gy = ea - eb
            if gy == 0.0:
                y0, y1, ea_lo, eb_hi = y, y, ea, eb
                break
            if gy < 0.0:
                y0, g_lo, ea_lo = y, gy, ea
                if side == -1:
                    g_hi *= 0.5  # Illinois: the end kept twice counts half
                side = -1
            else:
                y1, g_hi, eb_hi = y, gy, eb
                if side == 1:
                    g_lo *= 0.5
                side = 1
        z = max(ea_lo, eb_hi)  # a below b at y0, b below a at y1: the crossing's height
        if z < np.inf:
            out[k, 0] = y0 if ea_lo >= eb_hi else y1
            out[k, 1] = z
    return out


@njit(parallel=True, cache=True)
def envelope_between(xs, ya, za, yb, zb, tool, X, Y):
    """The lower envelope of the two passes of `cusps` over the vertical lines (X[k], Y[k, m]):
    (n, M) heights, NaN where neither tool reaches."""
    n, M = Y.shape
    out = np.full((n, M), np.nan)
    reach = tool[T_REACH]
    for k in prange(n):
        x = X[k]
        if not x == x:
            continue
        i0, i1 = _reach_of(xs, x, reach)
        for m in range(M):
            z = min(_row_low(x, Y[k, m], xs, ya, za, i0, i1, tool), _row_low(x, Y[k, m], xs, yb, zb, i0, i1, tool))
            if z < np.inf:
                out[k, m] = z
    return out


def cusps_reference(xs, ya, za, yb, zb, tool, X, lo, hi, samples: int = 61) -> np.ndarray:
    """The slow twin of `cusps` for a service.toolpath.cutters.Tool: each envelope from
    `tool_low_reference` on every segment of its pass (no order, no pruning); on each plane
    x = X[k], the first of `samples` points of [lo, hi] where a's envelope is no longer below
    b's, then bisection between it and the point before (no regula falsi)."""
    xs, za, zb = (np.asarray(v, float) for v in (xs, za, zb))
    out = np.full((len(X), 2), np.nan)
    R = tool.rho_max

    def env(x, y, yr, z):
        best = math.inf
        for k in range(len(xs) - 1):
            near = min(xs[k], xs[k + 1]) - R <= x <= max(xs[k], xs[k + 1]) + R  # else out of reach: inf
            if near and np.isfinite(z[k]) and np.isfinite(z[k + 1]):
                best = min(best, tool_low_reference(x, y, (xs[k], yr, z[k]), (xs[k + 1], yr, z[k + 1]), tool))
        return best

    for k, x in enumerate(X):
        if not (lo[k] <= hi[k]):
            continue
        ys = np.linspace(lo[k], hi[k], samples)
        g = [env(x, y, ya, za) - env(x, y, yb, zb) for y in ys]
        m = next((j for j in range(samples) if g[j] >= 0), None)
        if m is None:  # a below b all the way: a's height at the far end
            y = ys[-1]
            top = env(x, y, ya, za)
        elif m == 0:  # b below a all the way: b's height at the near end
            y = ys[0]
            top = env(x, y, yb, zb)
        else:
            a, b = ys[m - 1], ys[m]
            for _ in range(60):
                c = (a + b) / 2
                if env(x, c, ya, za) - env(x, c, yb, zb) < 0:
                    a = c
                else:
                    b = c
            y = (a + b) / 2
            top = min(env(x, y, ya, za), env(x, y, yb, zb))
        if math.isfinite(top):
            out[k] = y, top
    return out
