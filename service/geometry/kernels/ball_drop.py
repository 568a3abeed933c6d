"""Drop-cutter against the exact faces (inverse offset, numba).

A ball of radius R lowered along the vertical line over (x, y) first touches the solid at
the highest point of the set of centres at distance R from its boundary: the maximum, over
the boundary's points p within R horizontally, of h(p) = p_z + sqrt(R^2 - |p_xy - q|^2).
The boundary is cut into faces, edges and vertices, and each gives its highest contact in
closed form where there is one:

- a face's interior: where the ball is tangent to it, C = p + R n (n outward, n_z > 0),
  i.e. the vertical line against the face's offset surface: a plane, a cylinder of radius
  r +- R, a cone with the same axis and angle, a sphere of radius r +- R, a torus of minor
  radius r +- R (a quadratic in z; a tilted torus is bracketed numerically), NURBS by
  Newton on (S + R n)_xy = q. The foot must lie inside the face (the exact in-face test of
  the projection kernel);
- an edge: a line in closed form (the ball tangent to the line, the foot on the segment),
  a horizontal circle in closed form, other circles and NURBS curves by sampling the arc
  and refining each local maximum of h by golden section;
- a vertex: v_z + sqrt(R^2 - d^2).

With R = 0 the same kernel gives the highest point of the solid on the vertical line (the
nominal point of the checking means); edges and vertices then hold no line but on a set of
measure zero and are left out.

The faces' contacts are in kernels/drop_faces.py. Candidates come from an XY grid: each primitive is registered in the cells its XY box grown
by R covers, sorted by the top of its box, so that the scan of a cell stops as soon as no
remaining primitive can hold a ball higher than the best one found.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cad.kinds import E_CIRCLE, E_LINE, EDGE, FACE
from service.geometry.kernels.ball_drop_faces import GRAZE, NEG, VERTICAL, face_drop, quadratic_roots
from service.geometry.kernels.nurbs import curve_derivs

EDGE_SAMPLES = 24  # samples of a non-horizontal circle or NURBS edge before refinement


# ---------------------------------------------------------------------------- edges, vertices


@njit(cache=True)
def edge_xyz(ei, t, edges, nurbs):
    g = edges.geo[ei]
    if edges.kind[ei] == E_CIRCLE:
        r = g[12]
        c, s = math.cos(t), math.sin(t)
        return (g[0] + r * (c * g[3] + s * g[6]), g[1] + r * (c * g[4] + s * g[7]), g[2] + r * (c * g[5] + s * g[8]))
    C = curve_derivs(int(g[0]), t, nurbs.c_int, nurbs.c_knots, nurbs.c_poles)
    return C[0, 0], C[0, 1], C[0, 2]


@njit(cache=True)
def _h(px, py, pz, qx, qy, R2):
    """Centre height of a ball over (qx, qy) touching p, NEG out of reach or grazing."""
    d2 = (px - qx) ** 2 + (py - qy) ** 2
    if d2 > R2:
        return NEG
    rise = math.sqrt(R2 - d2)
    if rise < GRAZE and R2 > 0.0:
        return NEG
    return pz + rise


@njit(cache=True)
def edge_drop(ei, qx, qy, R, P, edges, nurbs, floor=NEG):
    """Highest centre height over (qx, qy) of a ball touching edge ei away from its end
    points (those are vertices), or NEG; the contact point into P. A contact no higher than
    `floor` (one known already) may be left unrefined."""
    g = edges.geo[ei]
    k = edges.kind[ei]
    R2 = R * R
    if k == E_LINE:
        dx, dy, dz = g[3] - g[0], g[4] - g[1], g[5] - g[2]
        L = math.sqrt(dx * dx + dy * dy + dz * dz)
        if L < 1e-12:
            return NEG  # degenerate (a pole): its vertex stands for it
        ux, uy, uz = dx / L, dy / L, dz / L
        if abs(uz) >= VERTICAL:
            return NEG  # a vertical line is first touched at its upper vertex
        wx, wy = qx - g[0], qy - g[1]
        A = wx * wx + wy * wy
        kk = wx * ux + wy * uy
        # |w|^2 - (w.u)^2 = R^2, w = (wx, wy, t): the upper root is the first contact
        t_hi, t_lo, nr = quadratic_roots(1.0 - uz * uz, -2.0 * kk * uz, A - kk * kk - R2)
        if nr == 0:
            return NEG
        s = (kk + t_hi * uz) / L
        if s <= 0.0 or s >= 1.0:
            return NEG
        P[0], P[1], P[2] = g[0] + s * dx, g[1] + s * dy, g[2] + s * dz
        if t_hi - s * dz < GRAZE:
            return NEG
        return g[2] + t_hi
    if k == E_CIRCLE:
        t0, t1 = g[13], g[14]
        if abs(g[11]) >= VERTICAL:
            # horizontal circle: the point nearest to q in XY
            ax = (qx - g[0]) * g[3] + (qy - g[1]) * g[4]
            ay = (qx - g[0]) * g[6] + (qy - g[1]) * g[7]
            if ax * ax + ay * ay < 1e-24:
                t = t0  # q over the centre: every point is as near
            else:
                t = t0 + ((math.atan2(ay, ax) - t0) % (2.0 * math.pi))
                if t >= t1:
                    return NEG
            px, py, pz = edge_xyz(ei, t, edges, nurbs)
            z = _h(px, py, pz, qx, qy, R2)
            if z > NEG:
                P[0], P[1], P[2] = px, py, pz
            return z
    else:
        t0, t1 = g[1], g[2]
    # sampled arc, each local maximum refined by golden section, on h extended past the
    # reach of the ball by a penalty that keeps rising towards it: a sampling coarser than
    # the short stretch within R of q still brackets it
    n = EDGE_SAMPLES
    K = 10.0 / max(R, 1e-6)
    hs = np.empty(n + 1)
    zs = np.empty(n + 1)
    d2s = np.empty(n + 1)
    for i in range(n + 1):
        px, py, pz = edge_xyz(ei, t0 + (t1 - t0) * i / n, edges, nurbs)
        hs[i] = _h_ext(px, py, pz, qx, qy, R2, K)
        zs[i], d2s[i] = pz, (px - qx) ** 2 + (py - qy) ** 2
    best = NEG
    dt = (t1 - t0) / n
    gr = 0.5 * (math.sqrt(5.0) - 1.0)
    found = np.full(n + 1, np.nan)  # the contacts within reach these refinements ended at
    for i in range(n + 1):
        if (i > 0 and hs[i - 1] > hs[i]) or (i < n and hs[i + 1] > hs[i]):
            continue
        a, b = t0 + dt * max(0, i - 1), t0 + dt * min(n, i + 1)
        c, d = b - gr * (b - a), a + gr * (b - a)
        x, y, zz = edge_xyz(ei, c, edges, nurbs)
        hc = _h_ext(x, y, zz, qx, qy, R2, K)
        x, y, zz = edge_xyz(ei, d, edges, nurbs)
        hd = _h_ext(x, y, zz, qx, qy, R2, K)
        for _ in range(80):
            if hc > hd:
                b, d, hd = d, c, hc
                c = b - gr * (b - a)
                x, y, zz = edge_xyz(ei, c, edges, nurbs)
                hc = _h_ext(x, y, zz, qx, qy, R2, K)
            else:
                a, c, hc = c, d, hd
                d = a + gr * (b - a)
                x, y, zz = edge_xyz(ei, d, edges, nurbs)
                hd = _h_ext(x, y, zz, qx, qy, R2, K)
            if b - a < 1e-13 * (1.0 + abs(a)):
                break
        t = 0.5 * (a + b)
        if t <= t0 or t >= t1:
            continue  # at an end point: the vertex
        px, py, pz = edge_xyz(ei, t, edges, nurbs)
        z = _h(px, py, pz, qx, qy, R2)
        if z > NEG:
            found[i] = t
        if z > best:
            best = z
            P[0], P[1], P[2] = px, py, pz
    # and every stretch within reach, around each nearest point in XY of the samples: where the
    # curve rises beyond the reach faster than the penalty, the highest contact on a stretch
    # is no local maximum of the samples (a tilted circle passing at grazing reach)
    for i in range(n + 1):
        if (i > 0 and d2s[i - 1] < d2s[i]) or (i < n and d2s[i + 1] < d2s[i]):
            continue
        i0, i1 = i, i  # the samples within reach around i, and one more on each side
        while i0 > 0 and d2s[i0 - 1] <= R2:
            i0 -= 1
        while i1 < n and d2s[i1 + 1] <= R2:
            i1 += 1
        i0, i1 = max(0, i0 - 1), min(n, i1 + 1)
        top, rise = zs[i0], 0.0  # the curve's z there is within twice its sampled steps of them
        for k in range(i0, i1):
            top = max(top, zs[k + 1])
            rise = max(rise, abs(zs[k + 1] - zs[k]))
        if top + 2.0 * rise + R <= max(best, floor):
            continue  # no contact of this stretch can be higher than one found
        known = False  # a refinement above ended within reach on this stretch: its contact holds
        for k in range(n + 1):
            if found[k] >= t0 + dt * i0 and found[k] <= t0 + dt * i1:
                known = True
        if known:
            continue
        Pt = np.zeros(3)
        z = _stretch_contact(ei, i, n, t0, dt, d2s, qx, qy, R2, Pt, edges, nurbs)
        if z > best:
            best = z
            P[0], P[1], P[2] = Pt[0], Pt[1], Pt[2]
    return best


@njit(cache=True)
def _d2(ei, t, qx, qy, edges, nurbs):
    px, py, _ = edge_xyz(ei, t, edges, nurbs)
    return (px - qx) ** 2 + (py - qy) ** 2


@njit(cache=True)
def _reach_end(ei, inside, outside, qx, qy, R2, edges, nurbs):
    """The end of a stretch within reach between a parameter inside it and one outside."""
    for _ in range(100):
        mid = 0.5 * (inside + outside)
        if _d2(ei, mid, qx, qy, edges, nurbs) <= R2:
            inside = mid
        else:
            outside = mid
        if abs(outside - inside) < 1e-14 * (1.0 + abs(inside)):
            break
    return inside


@njit(cache=True)
def _golden_max(ei, lo, hi, qx, qy, R2, edges, nurbs):
    """The parameter of the highest ball centre touching the curve on [lo, hi] (within reach)."""
    gr = 0.5 * (math.sqrt(5.0) - 1.0)
    c, d = hi - gr * (hi - lo), lo + gr * (hi - lo)
    x, y, z = edge_xyz(ei, c, edges, nurbs)
    hc = _h_ext(x, y, z, qx, qy, R2, 0.0)
    x, y, z = edge_xyz(ei, d, edges, nurbs)
    hd = _h_ext(x, y, z, qx, qy, R2, 0.0)
    for _ in range(100):
        if hc > hd:
            hi, d, hd = d, c, hc
            c = hi - gr * (hi - lo)
            x, y, z = edge_xyz(ei, c, edges, nurbs)
            hc = _h_ext(x, y, z, qx, qy, R2, 0.0)
        else:
            lo, c, hc = c, d, hd
            d = lo + gr * (hi - lo)
            x, y, z = edge_xyz(ei, d, edges, nurbs)
            hd = _h_ext(x, y, z, qx, qy, R2, 0.0)
        if hi - lo < 1e-13 * (1.0 + abs(lo)):
            break
    return 0.5 * (lo + hi)


@njit(cache=True)
def _stretch_contact(ei, i, n, t0, dt, d2s, qx, qy, R2, P, edges, nurbs):
    """The highest contact on the stretch of the curve within reach around sample i, a local
    minimum of the samples' XY distance d2s (none: NEG): the nearest point found first
    (golden section on [i - 1, i + 1]), the stretch's ends by bisection past the samples
    within reach, then every local maximum of 16 samples of the height on it refined."""
    gr = 0.5 * (math.sqrt(5.0) - 1.0)
    a, b = t0 + dt * max(0, i - 1), t0 + dt * min(n, i + 1)
    tm = t0 + dt * i
    if d2s[i] > R2:  # the samples stay out of reach: does the curve dip into it between them?
        lo, hi = a, b
        c, d = hi - gr * (hi - lo), lo + gr * (hi - lo)
        fc, fd = _d2(ei, c, qx, qy, edges, nurbs), _d2(ei, d, qx, qy, edges, nurbs)
        for _ in range(100):
            if fc < fd:
                hi, d, fd = d, c, fc
                c = hi - gr * (hi - lo)
                fc = _d2(ei, c, qx, qy, edges, nurbs)
            else:
                lo, c, fc = c, d, fd
                d = lo + gr * (hi - lo)
                fd = _d2(ei, d, qx, qy, edges, nurbs)
            if hi - lo < 1e-14 * (1.0 + abs(lo)):
                break
        tm = 0.5 * (lo + hi)
        if _d2(ei, tm, qx, qy, edges, nurbs) > R2:
            return NEG
        ta = _reach_end(ei, tm, a, qx, qy, R2, edges, nurbs)
        tb = _reach_end(ei, tm, b, qx, qy, R2, edges, nurbs)
    else:
        k = i
        while k > 0 and d2s[k - 1] <= R2:
            k -= 1
        ta = t0 if k == 0 else _reach_end(ei, t0 + dt * k, t0 + dt * (k - 1), qx, qy, R2, edges, nurbs)
        k = i
        while k < n and d2s[k + 1] <= R2:
            k += 1
        tb = t0 + dt * n if k == n else _reach_end(ei, t0 + dt * k, t0 + dt * (k + 1), qx, qy, R2, edges, nurbs)
    m = 16
    hs = np.empty(m + 1)
    for j in range(m + 1):
        x, y, z = edge_xyz(ei, ta + (tb - ta) * j / m, edges, nurbs)
        hs[j] = _h_ext(x, y, z, qx, qy, R2, 0.0)
    best = NEG
    for j in range(m + 1):
        if (j > 0 and hs[j - 1] > hs[j]) or (j < m and hs[j + 1] > hs[j]):
            continue
        lo, hi = ta + (tb - ta) * max(0, j - 1) / m, ta + (tb - ta) * min(m, j + 1) / m
        t = _golden_max(ei, lo, hi, qx, qy, R2, edges, nurbs)
        if t <= t0 or t >= t0 + dt * n:
            continue  # at an end point: the vertex
        px, py, pz = edge_xyz(ei, t, edges, nurbs)
        z = _h(px, py, pz, qx, qy, R2)
        if z > best:
            best = z
            P[0], P[1], P[2] = px, py, pz
    return best


@njit(cache=True)
def _h_ext(px, py, pz, qx, qy, R2, K):
    """h, continued beyond the ball's reach by pz - K (d^2 - R^2): continuous, and rising
    towards the stretch of the curve within reach."""
    d2 = (px - qx) ** 2 + (py - qy) ** 2
    if d2 > R2:
        return pz - K * (d2 - R2)
    return pz + math.sqrt(R2 - d2)


# ---------------------------------------------------------------------------- one line, through the index


@njit(cache=True)
def drop_one(qx, qy, R, low, stop_above, P, index, items, surf, trim, edges, nurbs):
    """(z, item, z_exact): the highest ball centre over (qx, qy) and the item touched (-1:
    none), written P[:3]; P[3] = 1 when that contact is a face's ambiguous in-face answer,
    z_exact then the highest of the others (the exact height lies between); P[4:7] the
    outward normal at the contact ((C - p) / R on an edge or a vertex).

    For reachability the scan may stop early: once a centre above stop_above is found, or
    once no remaining item can hold one above low."""
    grid, start, members = index.grid, index.start, index.members
    item_type, item_idx, item_box = items.type, items.idx, items.box
    x0, y0, cell, nx, ny = grid[0], grid[1], grid[2], int(grid[3]), int(grid[4])
    i = int(math.floor((qx - x0) / cell))
    j = int(math.floor((qy - y0) / cell))
    if i < 0 or j < 0 or i >= nx or j >= ny:
        P[3] = 0.0
        return NEG, -1, NEG
    c = j * nx + i
    best, best_it, exact = NEG, -1, NEG
    R2 = R * R
    Pt = np.zeros(7)
    P[3] = 0.0
    for m in range(start[c], start[c + 1]):
        it = members[m]
        if item_box[it, 5] + R <= max(best, low):
            break  # sorted by box top: nothing further can be higher
        # horizontal distance from q to the item's box
        dx = max(item_box[it, 0] - qx, 0.0, qx - item_box[it, 3])
        dy = max(item_box[it, 1] - qy, 0.0, qy - item_box[it, 4])
        d2 = dx * dx + dy * dy
        if d2 > R2 or (R == 0.0 and d2 > 1e-18):
            continue
        if item_box[it, 5] + math.sqrt(max(0.0, R2 - d2)) <= best:
            continue
        t = item_type[it]
        idx = item_idx[it]
        Pt[3] = 0.0
        if t == FACE:
            z = face_drop(idx, qx, qy, R, Pt, surf, trim, nurbs, items.seed_off)
        elif t == EDGE:
            # (its contacts no higher than an exact one found, or than low, change nothing)
            z = edge_drop(idx, qx, qy, R, Pt, edges, nurbs, max(exact, low))
        else:
            vx, vy, vz = edges.vert_xyz[idx, 0], edges.vert_xyz[idx, 1], edges.vert_xyz[idx, 2]
            z = _h(vx, vy, vz, qx, qy, R2)
            Pt[0], Pt[1], Pt[2] = vx, vy, vz
        if Pt[3] == 0.0 and z > exact:
            exact = z
        if z > best:
            best, best_it = z, it
            P[0], P[1], P[2], P[3] = Pt[0], Pt[1], Pt[2], Pt[3]
            if t == FACE:
                P[4], P[5], P[6] = Pt[4], Pt[5], Pt[6]
            else:
                P[4], P[5], P[6] = (qx - Pt[0]) / R, (qy - Pt[1]) / R, (z - Pt[2]) / R
            if best > stop_above:
                break
    return best, best_it, exact


@njit(parallel=True, cache=True)
def drop_many(xs, ys, R, index, items, surf, trim, edges, nurbs):
    """Per point: ball centre height (NaN where the ball meets nothing), the item touched
    (-1), the contact point and the outward normal there, and for a height from an ambiguous in-face answer the highest
    exact one below it (NaN elsewhere)."""
    n = len(xs)
    z = np.empty(n)
    item = np.empty(n, np.int64)
    P = np.empty((n, 3))
    N = np.zeros((n, 3))
    low = np.full(n, np.nan)
    chunk = min(1024, max(1, n // 8))  # a call of a few points still spread over the threads
    for ch in prange((n + chunk - 1) // chunk):
        Pt = np.zeros(7)
        for q in range(ch * chunk, min(n, (ch + 1) * chunk)):
            zz, it, ex = drop_one(xs[q], ys[q], R, NEG, 1e300, Pt, index, items, surf, trim, edges, nurbs)
            z[q] = zz if it >= 0 else np.nan
            item[q] = it
            P[q, 0], P[q, 1], P[q, 2] = Pt[0], Pt[1], Pt[2]
            if it >= 0:
                N[q, 0], N[q, 1], N[q, 2] = Pt[4], Pt[5], Pt[6]
            if Pt[3] != 0.0:
                low[q] = ex
    return z, item, P, N, low


@njit(parallel=True, cache=True)
def blocked_many(centres, R, slack, index, items, surf, trim, edges, nurbs):
    """Per centre: True when a ball dropped over it stops more than slack above it."""
    n = centres.shape[0]
    out = np.zeros(n, np.bool_)
    chunk = min(1024, max(1, n // 8))  # a call of a few points still spread over the threads
    for ch in prange((n + chunk - 1) // chunk):
        Pt = np.zeros(7)
        for q in range(ch * chunk, min(n, (ch + 1) * chunk)):
            lim = centres[q, 2] + slack
            zz, it, ex = drop_one(centres[q, 0], centres[q, 1], R, lim, lim, Pt, index, items, surf, trim, edges, nurbs)
            out[q] = zz > lim
    return out
