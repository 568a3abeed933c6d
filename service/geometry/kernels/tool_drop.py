"""Drop-cutter of a flat or a bull-nose end mill on the exact faces (numba), built on the
ball's (`kernels.drop.drop_one`).

A bull-nose tool of radius R and corner radius r is the union of the balls of radius r
whose centres fill the horizontal disc of radius r0 = R - r, r above the tip; a flat end
mill is the same with r = 0 (the "ball" of radius 0: the solid's highest point on a
vertical line). So, with f_r(x, y) the height of a ball of radius r dropped over (x, y),

    tip height = max over the disc |(x, y) - q| <= r0 of f_r(x, y) - r.

The maximum of f_r over the disc lies on its boundary circle or at an interior local
maximum of f_r. f_r is the upper envelope of the caps of the solid's points, and a local
maximum of an envelope of smooth caps is one cap's own, where the ball rests with a
vertical contact normal: over a vertex, over an edge's highest point or a horizontal
edge, over a face's point of vertical normal (a sphere's top, a horizontal cylinder's
top line, a cone's horizontal generator, a torus's top circle, a NURBS patch's summit),
or on a horizontal plane — whose region inside the disc either holds the disc's centre,
crosses the circle or is bounded inside the disc by horizontal edges. These are the
"marks" (`service.geometry.tool_drop` lists them per part): f_r evaluated at each mark's
point nearest q within the disc, and at q, bounds the maximum from below and reaches it
at an interior maximum.

On the circle the maximum is one-dimensional: f_r is sampled at SAMPLES_PER_MM (at least
MIN_SAMPLES) points, and the highest local maxima of the samples are refined by Brent's
method (golden section with parabolic steps, which converges on any continuous unimodal
bracket and on a jump — a wall's top under a flat end — to its upper side). What sampling
can miss is a bump of f_r along the circle narrower than the sample step (0.25 mm) that
stands above every sample: a feature of the solid under 0.25 mm wide met only by the
tool's rim, which the test part has none of; `tool_drop_reference` is the slow twin that
would see it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from service.geometry.kernels.drop import NEG, drop_one

MK_POINT, MK_SEG, MK_ARC = range(3)
MK_ROW = 12  # mark row: kind, then point x y z | seg x0 y0 x1 y1 z | arc cx cy r t0 t1 Xx Xy Yx Yy z
SAMPLE_STEP = 0.25  # mm of the circle between samples
MIN_SAMPLES = 24
REFINE = 4  # local maxima of the samples refined
PHI_TOL = 1e-10  # rad: Brent's bracket at the end (1e-9 mm on a 10 mm circle; a smooth maximum's height is then exact)
GOLD = 0.3819660112501051


@njit(cache=True)
def _ball(x, y, r, low, stop, P, args):
    index, items, surf, trim, edges, nurbs = args
    z, it, _ = drop_one(x, y, r, low, stop, P, index, items, surf, trim, edges, nurbs)
    if it < 0:
        return NEG, -1
    return z, it


@njit(cache=True)
def _mark_xy(mk, qx, qy):
    """The mark's point nearest q in XY and its direct height (NaN: evaluate f_r there)."""
    k = int(mk[0])
    if k == MK_POINT:
        return mk[1], mk[2], mk[3]
    if k == MK_SEG:
        ax, ay, bx, by = mk[1], mk[2], mk[3], mk[4]
        dx, dy = bx - ax, by - ay
        L2 = dx * dx + dy * dy
        t = 0.0 if L2 <= 0 else min(1.0, max(0.0, ((qx - ax) * dx + (qy - ay) * dy) / L2))
        return ax + t * dx, ay + t * dy, mk[5]
    cx, cy, r, t0, t1 = mk[1], mk[2], mk[3], mk[4], mk[5]
    Xx, Xy, Yx, Yy = mk[6], mk[7], mk[8], mk[9]
    wx, wy = qx - cx, qy - cy
    t = math.atan2(wx * Yx + wy * Yy, wx * Xx + wy * Xy)
    while t < t0:
        t += 2 * math.pi
    while t >= t0 + 2 * math.pi:
        t -= 2 * math.pi
    if t > t1:  # outside the arc: its nearer end
        d1 = t - t1
        d0 = t0 + 2 * math.pi - t
        t = t1 if d1 <= d0 else t0
    c, s = math.cos(t), math.sin(t)
    return cx + r * (c * Xx + s * Yx), cy + r * (c * Xy + s * Yy), mk[10]


@njit(cache=True)
def _brent_max(qx, qy, rho, r, a, b, x, fx, P, args):
    """Brent's minimisation of -f_r on the circle between angles a < x < b (fx = f(x))."""
    w = v = x
    fw = fv = fx
    d = e = 0.0
    for _ in range(100):
        m = 0.5 * (a + b)
        tol1 = PHI_TOL
        if abs(x - m) <= 2 * tol1 - 0.5 * (b - a):
            break
        use_golden = True
        if abs(e) > tol1:
            rr = (x - w) * (fv - fx)  # parabola through x, w, v of -f: signs flipped below
            qq = (x - v) * (fw - fx)
            pp = (x - v) * qq - (x - w) * rr
            qq = 2 * (qq - rr)
            if qq > 0:
                pp = -pp
            qq = abs(qq)
            if abs(pp) < abs(0.5 * qq * e) and pp > qq * (a - x) and pp < qq * (b - x):
                e, d = d, pp / qq
                u = x + d
                if u - a < 2 * tol1 or b - u < 2 * tol1:
                    d = tol1 if m >= x else -tol1
                use_golden = False
        if use_golden:
            e = (b - x) if x < m else (a - x)
            d = GOLD * e
        u = x + (d if abs(d) >= tol1 else (tol1 if d > 0 else -tol1))
        fu, _ = _ball(qx + rho * math.cos(u), qy + rho * math.sin(u), r, NEG, 1e300, P, args)
        if fu >= fx:
            if u >= x:
                a = x
            else:
                b = x
            v, fv, w, fw, x, fx = w, fw, x, fx, u, fu
        else:
            if u < x:
                a = u
            else:
                b = u
            if fu >= fw or w == x:
                v, fv, w, fw = w, fw, u, fu
            elif fu >= fv or v == x or v == w:
                v, fv = u, fu
    return x, fx


@njit(cache=True)
def tool_drop_one(qx, qy, r, rho, stop, P, best_P, args, marks, mindex):
    """The highest corner-ball centre over the disc of radius rho about q (the tip is r
    below it), NEG where nothing is under the tool; best_P[:7] the contact of the ball
    that holds it (as drop_one's P), best_P[7:9] that ball's centre XY. With stop < 1e300
    (reachability), returns as soon as a height above stop is found."""
    best = NEG
    # the centre
    z, it = _ball(qx, qy, r, NEG, stop, P, args)
    if z > best:
        best = z
        best_P[:7] = P[:7]
        best_P[7], best_P[8] = qx, qy
    if best > stop or rho <= 0.0:
        return best
    # the marks within the disc
    grid, start, members = mindex.grid, mindex.start, mindex.members
    i = int(math.floor((qx - grid[0]) / grid[2]))
    j = int(math.floor((qy - grid[1]) / grid[2]))
    if 0 <= i < int(grid[3]) and 0 <= j < int(grid[4]):
        c = j * int(grid[3]) + i
        for m in range(start[c], start[c + 1]):
            mk = marks[members[m]]
            x, y, zd = _mark_xy(mk, qx, qy)
            if (x - qx) ** 2 + (y - qy) ** 2 > rho * rho * (1 + 1e-14) + 1e-24:
                continue
            z, it = _ball(x, y, r, max(best, NEG), stop, P, args)
            if not math.isnan(zd) and zd + r > z:
                z = zd + r
                P[0], P[1], P[2], P[4], P[5], P[6] = x, y, zd, 0.0, 0.0, 1.0
            if z > best:
                best = z
                best_P[:7] = P[:7]
                best_P[7], best_P[8] = x, y
                if best > stop:
                    return best
    # the circle
    n = max(MIN_SAMPLES, int(math.ceil(2 * math.pi * rho / SAMPLE_STEP)))
    g = np.empty(n)
    h = 2 * math.pi / n
    for k in range(n):
        t = k * h
        g[k], _ = _ball(qx + rho * math.cos(t), qy + rho * math.sin(t), r, NEG, stop, P, args)
        if g[k] > stop:
            return g[k]
    cand = np.full(REFINE, -1)
    for k in range(n):
        gk = g[k]
        if gk <= NEG or gk < g[k - 1] or gk < g[(k + 1) % n]:
            continue
        # keep the REFINE highest local maxima
        lo = 0
        for s in range(1, REFINE):
            if cand[s] < 0 or (cand[lo] >= 0 and g[cand[s]] < g[cand[lo]]):
                lo = s
        if cand[lo] < 0 or g[cand[lo]] < gk:
            cand[lo] = k
    for s in range(REFINE):
        k = cand[s]
        if k < 0:
            continue
        t, z = _brent_max(qx, qy, rho, r, (k - 1) * h, (k + 1) * h, k * h, g[k], P, args)
        if z > best:
            zz, it = _ball(qx + rho * math.cos(t), qy + rho * math.sin(t), r, NEG, 1e300, P, args)
            best = zz
            best_P[:7] = P[:7]
            best_P[7], best_P[8] = qx + rho * math.cos(t), qy + rho * math.sin(t)
    return best


@njit(parallel=True, cache=True)
def tool_drop_many(xs, ys, r, rho, index, items, surf, trim, edges, nurbs, marks, mindex):
    """Per line: the corner-ball centre height (NaN: nothing under the tool), the contact
    point, its outward normal and the XY of the ball's centre that holds it."""
    n = len(xs)
    z = np.empty(n)
    P = np.empty((n, 3))
    N = np.zeros((n, 3))
    C = np.empty((n, 2))
    chunk = 256
    for ch in prange((n + chunk - 1) // chunk):
        Pt = np.zeros(7)
        B = np.zeros(9)
        args = (index, items, surf, trim, edges, nurbs)
        for q in range(ch * chunk, min(n, (ch + 1) * chunk)):
            zz = tool_drop_one(xs[q], ys[q], r, rho, 1e300, Pt, B, args, marks, mindex)
            z[q] = zz if zz > NEG else np.nan
            P[q, 0], P[q, 1], P[q, 2] = B[0], B[1], B[2]
            N[q, 0], N[q, 1], N[q, 2] = B[4], B[5], B[6]
            C[q, 0], C[q, 1] = B[7], B[8]
    return z, P, N, C


@njit(parallel=True, cache=True)
def tool_blocked_many(tips, r, rho, slack, index, items, surf, trim, edges, nurbs, marks, mindex):
    """Per tip position: True when the tool dropped over it stops more than slack above."""
    n = tips.shape[0]
    out = np.zeros(n, np.bool_)
    chunk = 256
    for ch in prange((n + chunk - 1) // chunk):
        Pt = np.zeros(7)
        B = np.zeros(9)
        args = (index, items, surf, trim, edges, nurbs)
        for q in range(ch * chunk, min(n, (ch + 1) * chunk)):
            lim = tips[q, 2] + r + slack
            out[q] = tool_drop_one(tips[q, 0], tips[q, 1], r, rho, lim, Pt, B, args, marks, mindex) > lim
    return out
