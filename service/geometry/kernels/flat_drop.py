"""Drop-cutter of a flat or a bull-nose end mill on the exact faces (numba), built on the
ball's (`kernels.ball_drop.drop_one`).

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
"marks" (`service.geometry.flat_drop` lists them per part): f_r evaluated at each mark's
point nearest q within the disc, and at q, bounds the maximum from below and reaches it
at an interior maximum.

On the circle the maximum is one-dimensional: f_r is sampled every SAMPLE_STEP (at least
MIN_SAMPLES points), and the highest strict local maxima of the samples are refined by
Brent's method (golden section with parabolic steps, which converges on any continuous
unimodal bracket and on a jump — a wall's top under a flat end — to its upper side). What
sampling can miss is a bump of f_r along the circle narrower than the sample step that
stands above every sample. A horizontal top crossing the circle cannot hide so (its edges
inside the disc are marks); what is left is a sloped sliver under 0.5 mm wide met only
by the tool's rim, which the test part has none of; `tool_drop_reference` is the slow
twin that would see it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from service.geometry.kernels.ball_drop import NEG, drop_one, edge_xyz
from service.geometry.kernels.ball_drop_faces import GRAZE

MK_POINT, MK_SEG, MK_ARC, MK_LINE, MK_CURVE = range(5)
# mark row: kind, then point x y z | seg x0 y0 x1 y1 z | arc cx cy r t0 t1 Xx Xy Yx Yy z |
# line (a sloped straight edge) x0 y0 z0 x1 y1 z1 | curve (a piece of a curved edge) edge
# t0 t1 z_max
MK_ROW = 12
STEEP = 1e6  # the continuation of a cap past the tool's reach: falling this fast, continuous
RIM_GRAZE = 1e-9  # mm: a point this close to a flat end's rim, or outside, does not hold it
SAMPLE_STEP = 0.5  # mm of the circle between samples
MIN_SAMPLES = 24
REFINE = 4  # local maxima of the samples refined
REFINE_BELOW = 0.5  # mm: a sample's maximum this far below the best is not refined (a face's smooth peak
# rises above its samples by g'' h^2 / 8; the edges' and vertices' sharp ones are marks, exact)
PHI_TOL = 1e-7  # rad: Brent's bracket at the end: a smooth maximum's height is then exact to g'' (5e-7 mm)^2; the kinks (edges crossing the rim) are marks, exact
GOLD = 0.3819660112501051


@njit(cache=True)
def corner_ball(x, y, r, low, stop, P, args):
    index, items, surf, trim, edges, nurbs = args
    z, it, _ = drop_one(x, y, r, low, stop, P, index, items, surf, trim, edges, nurbs)
    if it < 0:
        return NEG, -1
    return z, it


@njit(cache=True)
def mark_xy(mk, qx, qy):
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
def _cap(z, d, r, rho):
    """The highest corner-ball centre over a point of the solid at height z, d from q in
    XY: r above it while the point is under the flat disc, then on the corner ball's
    sphere; NEG out of reach (r = 0: under the disc only). A graze does not hold the tool,
    as it does not hold the ball (kernels.drop_faces.GRAZE): a corner ball touching the
    point less than GRAZE above its equator, or a flat end's rim within RIM_GRAZE of it —
    the tool's side flush with a wall slides down it (the 2R slot)."""
    w = d - rho
    if r == 0.0:
        return z if w <= -RIM_GRAZE else NEG
    if w <= 0.0:
        return z + r
    if w >= r:
        return NEG
    rise = math.sqrt(r * r - w * w)
    return z + rise if rise >= GRAZE else NEG


@njit(cache=True)
def _line_cap(mk, qx, qy, r, rho):
    """(value, t) the highest corner-ball centre over a sloped straight edge: max over t of
    z(t) + sqrt(r^2 - (d(t) - rho)+^2), d(t) the XY distance of the edge's point to q —
    a linear plus a concave function of t (d is convex, (d - rho)+^2 convex, the root of r^2
    minus it concave and decreasing), so one golden-section search finds it. r = 0: the
    edge's part within the disc, highest at one of its ends."""
    ax, ay, az, bx, by, bz = mk[1], mk[2], mk[3], mk[4], mk[5], mk[6]
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    # the edge's stretch within reach, rho + r of q: a quadratic in t
    reach = rho + r if r > 0 else rho - RIM_GRAZE
    fx, fy = ax - qx, ay - qy
    A, B, C = L2, 2 * (fx * dx + fy * dy), fx * fx + fy * fy - reach * reach
    if A <= 1e-300:
        return (_cap(max(az, bz), math.sqrt(fx * fx + fy * fy), r, rho), 0.0)
    disc = B * B - 4 * A * C
    if disc < 0:
        return NEG, 0.0
    sq = math.sqrt(disc)
    t0, t1 = max(0.0, (-B - sq) / (2 * A)), min(1.0, (-B + sq) / (2 * A))
    if t0 > t1:
        return NEG, 0.0
    if r == 0.0:  # linear in t: the higher end of the stretch
        t = t1 if bz >= az else t0
        return az + t * (bz - az), t
    lo, hi = t0, t1
    for _ in range(80):
        if hi - lo < 1e-13:
            break
        m1, m2 = lo + GOLD * (hi - lo), hi - GOLD * (hi - lo)
        v1 = _cap(az + m1 * (bz - az), math.hypot(fx + m1 * dx, fy + m1 * dy), r, rho)
        v2 = _cap(az + m2 * (bz - az), math.hypot(fx + m2 * dx, fy + m2 * dy), r, rho)
        if v1 >= v2:
            hi = m2
        else:
            lo = m1
    t = (lo + hi) / 2
    return _cap(az + t * (bz - az), math.hypot(fx + t * dx, fy + t * dy), r, rho), t


@njit(cache=True)
def _cap_ext(z, d, r, rho):
    """_cap, continued past the reach by a steep fall (a golden-section search then sees
    one continuous function)."""
    w = d - rho
    if w <= 0.0:
        return z + r
    if w >= r:
        return z - STEEP * (w - r)
    return z + math.sqrt(r * r - w * w)


@njit(cache=True)
def _curve_cap(mk, qx, qy, r, rho, edges, nurbs):
    """(value, x, y, z) the highest corner-ball centre over a short piece of a curved edge:
    a golden-section search on its parameter (the piece is short enough to be unimodal:
    nearly straight, where the cap is linear plus concave as on a line)."""
    ei, lo, hi = int(mk[1]), mk[2], mk[3]
    rs = rho if r > 0 else rho - 2 * RIM_GRAZE  # a flat end: searched within its rim's graze
    # golden section, one evaluation per step
    m1, m2 = hi - (1 - GOLD) * (hi - lo), lo + (1 - GOLD) * (hi - lo)
    x, y, z = edge_xyz(ei, m1, edges, nurbs)
    f1 = _cap_ext(z, math.hypot(x - qx, y - qy), r, rs)
    x, y, z = edge_xyz(ei, m2, edges, nurbs)
    f2 = _cap_ext(z, math.hypot(x - qx, y - qy), r, rs)
    tol = 1e-12 * max(1.0, abs(lo) + abs(hi))
    for _ in range(100):
        if hi - lo < tol:
            break
        if f1 >= f2:
            hi, m2, f2 = m2, m1, f1
            m1 = hi - (1 - GOLD) * (hi - lo)
            x, y, z = edge_xyz(ei, m1, edges, nurbs)
            f1 = _cap_ext(z, math.hypot(x - qx, y - qy), r, rs)
        else:
            lo, m1, f1 = m1, m2, f2
            m2 = lo + (1 - GOLD) * (hi - lo)
            x, y, z = edge_xyz(ei, m2, edges, nurbs)
            f2 = _cap_ext(z, math.hypot(x - qx, y - qy), r, rs)
    best, bx, by, bz = NEG, 0.0, 0.0, 0.0
    for t in (mk[2], mk[3], 0.5 * (lo + hi)):  # the piece's ends too (a maximum at its end)
        x, y, z = edge_xyz(ei, t, edges, nurbs)
        v = _cap(z, math.hypot(x - qx, y - qy), r, rho)
        if v > best:
            best, bx, by, bz = v, x, y, z
    return best, bx, by, bz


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
        fu, _ = corner_ball(qx + rho * math.cos(u), qy + rho * math.sin(u), r, NEG, 1e300, P, args)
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
def highest_within(qx, qy, index, box, reach):
    """(indexed, top): whether q is in the index's grid, and the highest box top (NEG: none)
    among its cell's items within `reach` of q in XY (the items listed highest first)."""
    grid, start, members = index.grid, index.start, index.members
    i = int(math.floor((qx - grid[0]) / grid[2]))
    j = int(math.floor((qy - grid[1]) / grid[2]))
    if i < 0 or j < 0 or i >= int(grid[3]) or j >= int(grid[4]):
        return False, NEG
    c = j * int(grid[3]) + i
    for m in range(start[c], start[c + 1]):
        it = members[m]
        dx = max(box[it, 0] - qx, 0.0, qx - box[it, 3])
        dy = max(box[it, 1] - qy, 0.0, qy - box[it, 4])
        if dx * dx + dy * dy <= reach * reach:
            return True, box[it, 5]
    return True, NEG


@njit(cache=True)
def circle_max(qx, qy, rho, r, stop, best, P, best_P, args):
    """The highest of best and f_r on the circle of radius rho about q (f_r: the drop of a
    ball of radius r, args its drop-cutter's), best_P[:7] its contact and best_P[7:9] the
    ball's XY where the circle gives it; with stop < 1e300, returns as soon as a value above
    stop is found (see the module's docstring for what the sampling can miss)."""
    # the circle: the samples' strict local maxima are refined (on a plane the whole circle
    # is one plateau, refined nowhere). A sample below the best so far is still computed:
    # next to a wall's top the peak can stand well above the samples either side of it
    reach = stop < 1e300  # reachability: only whether the tool stops above `stop` matters
    # (and then MIN_SAMPLES only: a blocking face the samples miss leaves the point reachable,
    # its excess the toolpath's — never excused without evidence)
    n = MIN_SAMPLES if reach else max(MIN_SAMPLES, int(math.ceil(2 * math.pi * rho / SAMPLE_STEP)))
    g = np.empty(n)
    h = 2 * math.pi / n
    for k in range(n):
        t = k * h
        # for reachability the ball kernel skips every item that cannot hold it above stop
        g[k], _ = corner_ball(qx + rho * math.cos(t), qy + rho * math.sin(t), r, stop if reach else NEG, stop, P, args)
        if g[k] > stop:
            return g[k]
    if reach:
        # no sample above: not refined (a peak between samples above stop would be missed,
        # and the point called reachable — the toolpath blamed, never excused)
        return best
    cand = np.full(REFINE, -1)
    for k in range(n):
        gk, ga, gb = g[k], g[k - 1], g[(k + 1) % n]
        if gk <= NEG or gk < ga or gk < gb or (gk == ga and gk == gb):
            continue
        # keep the REFINE highest local maxima
        lo = 0
        for s in range(1, REFINE):
            if cand[s] < 0 or (cand[lo] >= 0 and g[cand[s]] < g[cand[lo]]):
                lo = s
        if cand[lo] < 0 or g[cand[lo]] < gk:
            cand[lo] = k
    top = -1  # the highest sample holds the answer where nothing refines above it (a plateau)
    for k in range(n):
        if g[k] > best and (top < 0 or g[k] > g[top]):
            top = k
    if top >= 0:
        t = top * h
        best, _ = corner_ball(qx + rho * math.cos(t), qy + rho * math.sin(t), r, NEG, 1e300, P, args)
        best_P[:7] = P[:7]
        best_P[7], best_P[8] = qx + rho * math.cos(t), qy + rho * math.sin(t)
    for s in range(REFINE):
        k = cand[s]
        if k < 0 or g[k] < best - REFINE_BELOW:
            continue
        t, z = _brent_max(qx, qy, rho, r, (k - 1) * h, (k + 1) * h, k * h, g[k], P, args)
        if z > best:
            zz, it = corner_ball(qx + rho * math.cos(t), qy + rho * math.sin(t), r, NEG, 1e300, P, args)
            best = zz
            best_P[:7] = P[:7]
            best_P[7], best_P[8] = qx + rho * math.cos(t), qy + rho * math.sin(t)
    return best


@njit(cache=True)
def tool_drop_one(qx, qy, r, rho, stop, P, best_P, args, marks, mindex, bindex):
    """The highest corner-ball centre over the disc of radius rho about q (the tip is r
    below it), NEG where nothing is under the tool; best_P[:7] the contact of the ball
    that holds it (as drop_one's P), best_P[7:9] that ball's centre XY. With stop < 1e300
    (reachability), returns as soon as a height above stop is found."""
    best = NEG
    # the centre
    z, it = corner_ball(qx, qy, r, NEG, stop, P, args)
    if z > best:
        best = z
        best_P[:7] = P[:7]
        best_P[7], best_P[8] = qx, qy
    if best > stop or rho <= 0.0:
        return best
    # nothing within the tool's reach stands higher than the centre's contact: done (the
    # items of the ball's drop-cutter listed per cell, highest box first, within rho + r)
    indexed, top = highest_within(qx, qy, bindex, args[1].box, rho + r)
    if not indexed or top + r <= best:
        return best
    # the marks within the disc
    grid, start, members = mindex.grid, mindex.start, mindex.members
    i = int(math.floor((qx - grid[0]) / grid[2]))
    j = int(math.floor((qy - grid[1]) / grid[2]))
    if 0 <= i < int(grid[3]) and 0 <= j < int(grid[4]):
        c = j * int(grid[3]) + i
        for m in range(start[c], start[c + 1]):
            mk = marks[members[m]]
            kind = int(mk[0])
            if kind == MK_LINE:
                z, t = _line_cap(mk, qx, qy, r, rho)
                x, y, zd = mk[1] + t * (mk[4] - mk[1]), mk[2] + t * (mk[5] - mk[2]), mk[3] + t * (mk[6] - mk[3])
            elif kind == MK_CURVE:
                # the piece's bound: its top, capped at its box's distance; below what
                # matters (the best so far, or for reachability the height asked), skipped
                bx = max(mk[5] - qx, 0.0, qx - mk[7])
                by = max(mk[6] - qy, 0.0, qy - mk[8])
                w = math.sqrt(bx * bx + by * by) - rho
                if w > r + 1e-9:
                    continue  # out of reach
                bound = mk[4] + (r if w <= 0.0 else math.sqrt(max(0.0, r * r - w * w)) + 1e-9)
                if bound <= best or (stop < 1e300 and bound <= stop):
                    continue
                z, x, y, zd = _curve_cap(mk, qx, qy, r, rho, args[4], args[5])
            else:
                x, y, zd = mark_xy(mk, qx, qy)
                if math.isnan(zd):  # a face's place of vertical normal: f_r there, if under the disc
                    if (x - qx) ** 2 + (y - qy) ** 2 > rho * rho * (1 + 1e-14) + 1e-24:
                        continue
                    z, it = corner_ball(x, y, r, max(best, NEG), stop, P, args)
                    if z > best:
                        best = z
                        best_P[:7] = P[:7]
                        best_P[7], best_P[8] = x, y
                        if best > stop:
                            return best
                    continue
                z = _cap(zd, math.hypot(x - qx, y - qy), r, rho)  # a point of the solid
            if z > best:
                # the corner ball's centre: on the disc, towards the point
                d = math.hypot(x - qx, y - qy)
                k = min(1.0, rho / d) if d > 0 else 0.0
                cx, cy = qx + k * (x - qx), qy + k * (y - qy)
                best = z
                best_P[0], best_P[1], best_P[2], best_P[3] = x, y, zd, 0.0
                if r > 0:
                    best_P[4], best_P[5], best_P[6] = (cx - x) / r, (cy - y) / r, (z - zd) / r
                else:
                    best_P[4], best_P[5], best_P[6] = 0.0, 0.0, 1.0
                best_P[7], best_P[8] = cx, cy
                if best > stop:
                    return best
    return circle_max(qx, qy, rho, r, stop, best, P, best_P, args)


@njit(parallel=True, cache=True)
def _drop_lines(xs, ys, stops, r, rho, index, items, surf, trim, edges, nurbs, marks, mindex, bindex):
    """Per line, tool_drop_one with its stop: the corner-ball centre height (NEG: nothing
    under the tool), the contact point, its outward normal, the holding ball's XY."""
    n = len(xs)
    z = np.empty(n)
    P = np.empty((n, 3))
    N = np.zeros((n, 3))
    C = np.empty((n, 2))
    # a call of a few points (a pass's base sampling or a refinement: 60 on average in
    # technique a) still spread over the threads: chunks of 256 left one core idle
    chunk = min(256, max(1, n // 8))
    for ch in prange((n + chunk - 1) // chunk):
        Pt = np.zeros(7)
        B = np.zeros(9)
        args = (index, items, surf, trim, edges, nurbs)
        for q in range(ch * chunk, min(n, (ch + 1) * chunk)):
            z[q] = tool_drop_one(xs[q], ys[q], r, rho, stops[q], Pt, B, args, marks, mindex, bindex)
            P[q, 0], P[q, 1], P[q, 2] = B[0], B[1], B[2]
            N[q, 0], N[q, 1], N[q, 2] = B[4], B[5], B[6]
            C[q, 0], C[q, 1] = B[7], B[8]
    return z, P, N, C


def tool_drop_many(xs, ys, r, rho, index, items, surf, trim, edges, nurbs, marks, mindex, bindex):
    """Per line: the corner-ball centre height (NaN: nothing under the tool), the contact
    point, its outward normal and the XY of the ball's centre that holds it."""
    stops = np.full(len(xs), 1e300)
    z, P, N, C = _drop_lines(xs, ys, stops, r, rho, index, items, surf, trim, edges, nurbs, marks, mindex, bindex)
    return np.where(z > NEG, z, np.nan), P, N, C


def tool_blocked_many(tips, r, rho, slack, index, items, surf, trim, edges, nurbs, marks, mindex, bindex):
    """Per tip position: True when the tool dropped over it stops more than slack above."""
    lim = np.ascontiguousarray(tips[:, 2] + r + slack)
    xs, ys = np.ascontiguousarray(tips[:, 0]), np.ascontiguousarray(tips[:, 1])
    z = _drop_lines(xs, ys, lim, r, rho, index, items, surf, trim, edges, nurbs, marks, mindex, bindex)[0]
    return z > lim
