"""Signed distance of points to the exact boundary of a solid: numba kernels.

For each point Q: faces are pruned by their bounding boxes; for each candidate face the
foot of Q on the untrimmed surface is found in closed form (plane, cylinder, cone, sphere,
torus) or by Newton (NURBS); if the foot lies inside the face's trimming (tested against
the UV trimming segments through a per-face cell raster), it is the nearest point of that
face, else the nearest point is on the face's boundary edges (lines and circles in closed
form, NURBS curves by Newton). The sign is the outward normal's at a face point, the edge
pseudo-normal (sum of the two faces' normals) at an edge point. Points the kernel cannot
settle exactly (foot within the UV sampling band of a curved trim, nearest at a vertex,
Newton not converged) are flagged for OpenCascade.

Outputs: e (signed distance, > 0 outside), P (nearest point), face, support (cad.kinds
FACE, EDGE, VERTEX), n (outward normal or pseudo-normal at P), flag (0 exact, > 0 flagged).
The arrays come in the named tuples of `kernels.data` (surf, trim, edges, nurbs).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cad.kinds import CONE, CYLINDER, E_CIRCLE, E_LINE, EDGE, FACE, NURBS, PLANE, SPHERE, VERTEX
from service.geometry.kernels.data import Scratch
from service.geometry.kernels.nurbs import curve_derivs, surface_derivs
from service.geometry.kernels.trim import in_face

TWO_PI = 2.0 * math.pi
FLAG_UV_BAND, FLAG_VERTEX = 1, 2


# ---------------------------------------------------------------------------- feet on surfaces


@njit(cache=True, _nrt=False)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, _nrt=False)
def wrap_period(x, lo, per):
    if per <= 0.0:
        return x
    return lo + ((x - lo) % per)


@njit(cache=True, _nrt=False)
def canonical_foot(f, q, surf, P, n):
    """Foot of q on the untrimmed canonical surface of face f, written into P, with the
    outward unit normal there into n.

    Returns (ok, u, v, e): e = (q - P) . n.
    """
    kind, frame, prm, sgn, uv, uper, vper = surf.kind, surf.frame, surf.prm, surf.sgn, surf.uv, surf.uper, surf.vper
    o, X, Y, Z = frame[f, 0], frame[f, 1], frame[f, 2], frame[f, 3]
    d0, d1, d2 = q[0] - o[0], q[1] - o[1], q[2] - o[2]
    k = kind[f]
    s = sgn[f]
    if k == PLANE:
        u = d0 * X[0] + d1 * X[1] + d2 * X[2]
        v = d0 * Y[0] + d1 * Y[1] + d2 * Y[2]
        h = d0 * Z[0] + d1 * Z[1] + d2 * Z[2]
        for c in range(3):
            P[c] = q[c] - h * Z[c]
            n[c] = s * Z[c]
        return True, u, v, s * h
    h = d0 * Z[0] + d1 * Z[1] + d2 * Z[2]
    wx = d0 * X[0] + d1 * X[1] + d2 * X[2]
    wy = d0 * Y[0] + d1 * Y[1] + d2 * Y[2]
    rho = math.sqrt(wx * wx + wy * wy)
    if rho < 1e-12 and k != SPHERE:
        return False, 0.0, 0.0, 0.0  # on the axis: every direction is nearest
    u = math.atan2(wy, wx)
    u = wrap_period(u, uv[f, 0] - 1e-12, uper[f])
    cu, su = (wx / rho, wy / rho) if rho > 0 else (1.0, 0.0)
    rx0 = cu * X[0] + su * Y[0]
    rx1 = cu * X[1] + su * Y[1]
    rx2 = cu * X[2] + su * Y[2]
    if k == CYLINDER:
        r = prm[f, 0]
        P[0], P[1], P[2] = o[0] + r * rx0 + h * Z[0], o[1] + r * rx1 + h * Z[1], o[2] + r * rx2 + h * Z[2]
        n[0], n[1], n[2] = s * rx0, s * rx1, s * rx2
        return True, u, h, s * (rho - r)
    if k == CONE:
        R, a = prm[f, 0], prm[f, 1]
        sa, ca = math.sin(a), math.cos(a)
        vv = (rho - R) * sa + h * ca
        rad = R + vv * sa
        if rad < 0:
            return False, u, vv, 0.0  # the foot would be past the apex
        P[0], P[1], P[2] = (
            o[0] + rad * rx0 + vv * ca * Z[0],
            o[1] + rad * rx1 + vv * ca * Z[1],
            o[2] + rad * rx2 + vv * ca * Z[2],
        )
        n[0], n[1], n[2] = s * (ca * rx0 - sa * Z[0]), s * (ca * rx1 - sa * Z[1]), s * (ca * rx2 - sa * Z[2])
        return True, u, vv, s * ((rho - R) * ca - h * sa)
    if k == SPHERE:
        r = prm[f, 0]
        dist = math.sqrt(rho * rho + h * h)
        if dist < 1e-12:
            return False, 0.0, 0.0, 0.0
        v = math.asin(max(-1.0, min(1.0, h / dist)))
        n[0], n[1], n[2] = s * d0 / dist, s * d1 / dist, s * d2 / dist
        P[0], P[1], P[2] = o[0] + r * d0 / dist, o[1] + r * d1 / dist, o[2] + r * d2 / dist
        return True, u, v, s * (dist - r)
    # torus
    R, r = prm[f, 0], prm[f, 1]
    a, b = rho - R, h  # q relative to the tube centre, in the meridian plane
    t = math.sqrt(a * a + b * b)
    if t < 1e-12:
        return False, u, 0.0, 0.0
    v = wrap_period(math.atan2(b, a), uv[f, 2] - 1e-12, vper[f])
    ca, sb = a / t, b / t
    n[0], n[1], n[2] = s * (ca * rx0 + sb * Z[0]), s * (ca * rx1 + sb * Z[1]), s * (ca * rx2 + sb * Z[2])
    P[0] = o[0] + (R + r * ca) * rx0 + r * sb * Z[0]
    P[1] = o[1] + (R + r * ca) * rx1 + r * sb * Z[1]
    P[2] = o[2] + (R + r * ca) * rx2 + r * sb * Z[2]
    return True, u, v, s * (t - r)


@njit(cache=True)
def _f2(sid, u, v, q, ns_int, ns_knots, ns_poles):
    D = surface_derivs(sid, u, v, ns_int, ns_knots, ns_poles)
    rx, ry, rz = D[0, 0, 0] - q[0], D[0, 0, 1] - q[1], D[0, 0, 2] - q[2]
    return rx * rx + ry * ry + rz * rz, D


@njit(cache=True, inline="always")
def _dd(D, i, j, k, l):
    """D[i, j] . D[k, l], without the views a row of D would make."""
    return D[i, j, 0] * D[k, l, 0] + D[i, j, 1] * D[k, l, 1] + D[i, j, 2] * D[k, l, 2]


@njit(cache=True, inline="always")
def _dr(D, i, j, q):
    """D[i, j] . (S - q), S = D[0, 0]."""
    return D[i, j, 0] * (D[0, 0, 0] - q[0]) + D[i, j, 1] * (D[0, 0, 1] - q[1]) + D[i, j, 2] * (D[0, 0, 2] - q[2])


@njit(cache=True, _nrt=False)
def _block_lb(q, blocks, b):
    """A lower bound of |q − s|² over the seeds s of block b (data.seed_blocks)."""
    dx, dy, dz = blocks[b, 0] - q[0], blocks[b, 1] - q[1], blocks[b, 2] - q[2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz) - blocks[b, 3]
    return d * d if d > 0.0 else 0.0


@njit(cache=True, _nrt=False)
def nearest_seed(q, seeds, blocks):
    """The index of q's nearest seed (the lowest index of equals): the answer of a scan of
    every seed, the blocks whose bound cannot beat the best so far skipped — the nearest
    block first, for a tight bound at once."""
    nb = blocks.shape[0]
    side = int(math.sqrt(seeds.shape[0]) + 0.5)
    nbs = int(math.sqrt(nb) + 0.5)
    bs = side // nbs
    first, first_lb = 0, 1e300
    for b in range(nb):
        lb = _block_lb(q, blocks, b)
        if lb < first_lb:
            first, first_lb = b, lb
    best, bi = 1e300, 0
    for k in range(nb + 1):
        b = first if k == 0 else k - 1
        if k > 0 and (b == first or _block_lb(q, blocks, b) > best):
            continue
        bu, bv = b // nbs, b % nbs
        for iu in range(bu * bs, bu * bs + bs):
            for iv in range(bv * bs, bv * bs + bs):
                i = iu * side + iv
                dx, dy, dz = seeds[i, 2] - q[0], seeds[i, 3] - q[1], seeds[i, 4] - q[2]
                d2 = dx * dx + dy * dy + dz * dz
                if d2 < best or (d2 == best and i < bi):
                    best, bi = d2, i
    return bi


@njit(cache=True)
def nearest_seed_reference(q, seeds):
    """The slow twin: every seed, the first of equals."""
    best, bi = 1e300, 0
    for i in range(seeds.shape[0]):
        dx, dy, dz = seeds[i, 2] - q[0], seeds[i, 3] - q[1], seeds[i, 4] - q[2]
        d2 = dx * dx + dy * dy + dz * dz
        if d2 < best:
            best, bi = d2, i
    return bi


@njit(cache=True)
def nurbs_foot(f, q, uv, sgn, nurbs):
    """Nearest point of q on the NURBS surface within the face's UV box (see _nurbs_newton).

    At a degenerate point (a collapsed isoline or apex, where the normal is undefined) the
    optimality test means nothing: S does not depend on one parameter there. The directions
    in which the face leaves that point are then tried: if one descends towards q, Newton
    starts again just inside along it; if none does, the point is the face's nearest."""
    sid = nurbs.surf_id[f]
    ns_int, ns_knots, ns_poles = nurbs.s_int, nurbs.s_knots, nurbs.s_poles
    seeds = nurbs.s_seed[sid]
    bi = nearest_seed(q, seeds, nurbs.s_block[sid])
    u, v = seeds[bi, 0], seeds[bi, 1]
    for attempt in range(3):
        ok, u, v, P, n, e, clamped, degenerate = _nurbs_newton(f, q, sid, u, v, uv, sgn, nurbs)
        if not degenerate and clamped:
            # on a seam of a closed face (a revolution's, where u0 and u1 are the same points):
            # the seed was on the wrong side of it, and the face goes on across it
            u2, v2 = _across_seam(sid, u, v, uv[f], nurbs)
            if u2 != u or v2 != v:
                ok2, u2, v2, P2, n2, e2, clamped2, degenerate2 = _nurbs_newton(f, q, sid, u2, v2, uv, sgn, nurbs)
                if not degenerate2 and _dot(q - P2, q - P2) < _dot(q - P, q - P):
                    return ok2, u2, v2, P2, n2, e2, clamped2
        if not degenerate:
            return ok, u, v, P, n, e, clamped
        u0, u1, v0, v1 = uv[f, 0], uv[f, 1], uv[f, 2], uv[f, 3]
        D = surface_derivs(sid, u, v, ns_int, ns_knots, ns_poles)
        su = _dot(D[1, 0], D[1, 0]) < _dot(D[0, 1], D[0, 1])  # u is the parameter S ignores here
        best_dir, best_t = 0.0, 0.0
        for k in range(17):
            t = (u0 + (u1 - u0) * k / 16.0) if su else (v0 + (v1 - v0) * k / 16.0)
            Dk = (
                surface_derivs(sid, t, v, ns_int, ns_knots, ns_poles)
                if su
                else surface_derivs(sid, u, t, ns_int, ns_knots, ns_poles)
            )
            d = Dk[0, 1] if su else Dk[1, 0]
            # inwards from the bound the point sits on
            sign = 1.0
            if su:
                sign = 1.0 if v <= v0 + 1e-12 * (1 + abs(v1 - v0)) else -1.0
            else:
                sign = 1.0 if u <= u0 + 1e-12 * (1 + abs(u1 - u0)) else -1.0
            L = math.sqrt(_dot(d, d)) + 1e-300
            val = sign * ((q[0] - P[0]) * d[0] + (q[1] - P[1]) * d[1] + (q[2] - P[2]) * d[2]) / L
            if val > best_dir:
                best_dir, best_t = val, t
        if best_dir <= 1e-12 * (1 + math.sqrt(_dot(q - P, q - P))):
            return ok, u, v, P, n, e, True  # no way into the face gets nearer: the point is it
        step = 1e-3
        if su:
            u, v = best_t, (v + step * (v1 - v0)) if v <= v0 + 1e-12 * (1 + abs(v1 - v0)) else (v - step * (v1 - v0))
        else:
            v, u = best_t, (u + step * (u1 - u0)) if u <= u0 + 1e-12 * (1 + abs(u1 - u0)) else (u - step * (u1 - u0))
    return False, u, v, P, n, 0.0, False


@njit(cache=True)
def _across_seam(sid, u, v, box, nurbs):
    """(u, v) on the other side of a seam when (u, v) lies on a bound of the face's box that the
    surface closes onto itself (S(u0, v) = S(u1, v) within 1e-9 mm: a revolution's or a closed
    sweep's seam); else (u, v) itself."""
    ns_int, ns_knots, ns_poles = nurbs.s_int, nurbs.s_knots, nurbs.s_poles
    u0, u1, v0, v1 = box[0], box[1], box[2], box[3]
    eps_u, eps_v = 1e-12 * (1 + abs(u1 - u0)), 1e-12 * (1 + abs(v1 - v0))
    at_u = u <= u0 + eps_u or u >= u1 - eps_u
    at_v = v <= v0 + eps_v or v >= v1 - eps_v
    if at_u:
        a = surface_derivs(sid, u0, v, ns_int, ns_knots, ns_poles)[0, 0]
        b = surface_derivs(sid, u1, v, ns_int, ns_knots, ns_poles)[0, 0]
        if _dot(a - b, a - b) < 1e-18:
            return (u1 if u <= u0 + eps_u else u0), v
    if at_v:
        a = surface_derivs(sid, u, v0, ns_int, ns_knots, ns_poles)[0, 0]
        b = surface_derivs(sid, u, v1, ns_int, ns_knots, ns_poles)[0, 0]
        if _dot(a - b, a - b) < 1e-18:
            return u, (v1 if v <= v0 + eps_v else v0)
    return u, v


@njit(cache=True)
def _nurbs_newton(f, q, sid, u, v, uv, sgn, nurbs):
    """Projected Newton on |S(u, v) - q|^2 from (u, v), with backtracking (the distance never
    grows).

    Returns (ok, u, v, P, n_out, e, clamped, degenerate): ok when the end point satisfies the
    optimality conditions (zero gradient inside the box; on a bound, the gradient pushes
    outwards); clamped when it lies on a bound of the box (the nearest point of the face is
    then on its boundary); degenerate when the normal is undefined there."""
    ns_int, ns_knots, ns_poles = nurbs.s_int, nurbs.s_knots, nurbs.s_poles
    u0, u1, v0, v1 = uv[f, 0], uv[f, 1], uv[f, 2], uv[f, 3]
    fu, D = _f2(sid, u, v, q, ns_int, ns_knots, ns_poles)
    for _ in range(100):
        # S = D[0, 0], Su = D[1, 0], Sv = D[0, 1], r = S - q (scalars: no array per step)
        a11, a12, a22 = _dd(D, 1, 0, 1, 0), _dd(D, 1, 0, 0, 1), _dd(D, 0, 1, 0, 1)
        gu, gv = _dr(D, 1, 0, q), _dr(D, 0, 1, q)
        huu = a11 + _dr(D, 2, 0, q)
        huv = a12 + _dr(D, 1, 1, q)
        hvv = a22 + _dr(D, 0, 2, q)
        # active set: a parameter on its bound with the gradient pushing outwards is frozen
        fix_u = (u <= u0 and gu > 0) or (u >= u1 and gu < 0)
        fix_v = (v <= v0 and gv > 0) or (v >= v1 and gv < 0)
        if fix_u and fix_v:
            break
        # converged to 1e-11 mm (100 times inside the optimality test below): a further
        # step would only fight round-off, through a line search of 40 halvings
        if (fix_u or gu * gu <= 1e-22 * a11) and (fix_v or gv * gv <= 1e-22 * a22):
            break
        det = huu * hvv - huv * huv
        if fix_u:
            du, dv = 0.0, (-gv / hvv if hvv > 0 else -gv / (a22 + 1e-30))
        elif fix_v:
            du, dv = (-gu / huu if huu > 0 else -gu / (a11 + 1e-30)), 0.0
        elif det > 1e-300 and huu > 0:
            du = -(hvv * gu - huv * gv) / det
            dv = -(huu * gv - huv * gu) / det
        else:
            # the Hessian is indefinite (far from a saddle-shaped patch): Gauss-Newton, whose
            # matrix J^T J is positive semi-definite, with the line search below
            dg = a11 * a22 - a12 * a12
            if dg > 1e-300:
                du = -(a22 * gu - a12 * gv) / dg
                dv = -(a11 * gv - a12 * gu) / dg
            else:  # degenerate (the apex): a gradient step
                g2 = a11 + a22 + 1e-30
                du, dv = -gu / g2, -gv / g2
        t = 1.0
        moved = False
        step = 0.0
        g_now = gu * gu + gv * gv
        for _ls in range(40):
            nu_ = min(u1, max(u0, u + t * du))
            nv_ = min(v1, max(v0, v + t * dv))
            fn, Dn = _f2(sid, nu_, nv_, q, ns_int, ns_knots, ns_poles)
            ok_step = fn < fu
            if not ok_step and t == 1.0:
                # near the optimum the decrease of f drowns in round-off: f = |S - q|^2 carries
                # an absolute error ~ 2 |S - q| ulp(|S|), far above the gain of a step of a few
                # nm; take the Newton step when it shrinks the gradient instead, f growing by
                # no more than that round-off
                gnu, gnv = _dr(Dn, 1, 0, q), _dr(Dn, 0, 1, q)
                noise = 4e-15 * math.sqrt(fu) * (1.0 + abs(q[0]) + abs(q[1]) + abs(q[2]))
                ok_step = fn <= fu * (1 + 1e-12) + noise + 1e-24 and gnu * gnu + gnv * gnv < 0.25 * g_now
            if ok_step:
                step = abs(nu_ - u) + abs(nv_ - v)
                moved = step > 0
                u, v, fu, D = nu_, nv_, fn, Dn
                break
            t *= 0.5
        if not moved or step < 1e-16 * (1.0 + abs(u) + abs(v)):
            break
    r = D[0, 0] - q
    Su, Sv = D[1, 0], D[0, 1]
    gu, gv = _dot(Su, r), _dot(Sv, r)
    # optimality, per parameter: the tangential part of q - S along it is under 1e-9 mm, or
    # the parameter is on a bound with the gradient pushing outwards
    tu = 1e-9 * math.sqrt(_dot(Su, Su)) + 1e-300
    tv = 1e-9 * math.sqrt(_dot(Sv, Sv)) + 1e-300
    eps_u, eps_v = 1e-12 * (1 + abs(u1 - u0)), 1e-12 * (1 + abs(v1 - v0))
    at_u0, at_u1 = u <= u0 + eps_u, u >= u1 - eps_u
    at_v0, at_v1 = v <= v0 + eps_v, v >= v1 - eps_v
    ok_u = abs(gu) <= tu or (at_u0 and gu > 0) or (at_u1 and gu < 0)
    ok_v = abs(gv) <= tv or (at_v0 and gv > 0) or (at_v1 and gv < 0)
    clamped = (at_u0 and gu > tu) or (at_u1 and gu < -tu) or (at_v0 and gv > tv) or (at_v1 and gv < -tv)
    ok = ok_u and ok_v
    P = D[0, 0].copy()
    N = np.cross(Su, Sv)
    nn = math.sqrt(_dot(N, N))
    n = np.zeros(3)
    if nn < 1e-14:
        return ok, u, v, P, n, 0.0, clamped, True
    for c in range(3):
        n[c] = sgn[f] * N[c] / nn
    e = 0.0
    for c in range(3):
        e += (q[c] - P[c]) * n[c]
    return ok, u, v, P, n, e, clamped, False


# ---------------------------------------------------------------------------- edges


@njit(cache=True)
def edge_nearest(ei, q, edges, nurbs):
    """(d2, P, at_end): the nearest point of edge ei to q; at_end when it is an end point."""
    edge_kind, edge_geo = edges.kind, edges.geo
    nc_int, nc_knots, nc_poles = nurbs.c_int, nurbs.c_knots, nurbs.c_poles
    g = edge_geo[ei]
    P = np.empty(3)
    k = edge_kind[ei]
    if k == E_LINE:
        dx, dy, dz = g[3] - g[0], g[4] - g[1], g[5] - g[2]
        L2 = dx * dx + dy * dy + dz * dz
        t = 0.0 if L2 == 0.0 else ((q[0] - g[0]) * dx + (q[1] - g[1]) * dy + (q[2] - g[2]) * dz) / L2
        at_end = t <= 0.0 or t >= 1.0
        t = min(1.0, max(0.0, t))
        P[0], P[1], P[2] = g[0] + t * dx, g[1] + t * dy, g[2] + t * dz
    elif k == E_CIRCLE:
        r, t0, t1 = g[12], g[13], g[14]
        dx, dy, dz = q[0] - g[0], q[1] - g[1], q[2] - g[2]
        x = dx * g[3] + dy * g[4] + dz * g[5]
        y = dx * g[6] + dy * g[7] + dz * g[8]
        t = math.atan2(y, x) if (x * x + y * y) > 1e-24 else t0
        t = t0 + ((t - t0) % TWO_PI)
        at_end = False
        if t > t1:
            # outside the arc: the nearer end point
            at_end = True
            e0 = (math.cos(t0) * r - x) ** 2 + (math.sin(t0) * r - y) ** 2
            e1 = (math.cos(t1) * r - x) ** 2 + (math.sin(t1) * r - y) ** 2
            t = t0 if e0 <= e1 else t1
        c, s = math.cos(t), math.sin(t)
        for j in range(3):
            P[j] = g[j] + r * (c * g[3 + j] + s * g[6 + j])
    else:
        cid = int(g[0])
        t0, t1 = g[1], g[2]
        best, bt = 1e300, t0
        for i in range(17):
            t = t0 + (t1 - t0) * i / 16.0
            C = curve_derivs(cid, t, nc_int, nc_knots, nc_poles)
            d2 = (C[0, 0] - q[0]) ** 2 + (C[0, 1] - q[1]) ** 2 + (C[0, 2] - q[2]) ** 2
            if d2 < best:
                best, bt = d2, t
        t = bt
        for _ in range(50):
            C = curve_derivs(cid, t, nc_int, nc_knots, nc_poles)
            r0 = C[0] - q
            fval = _dot(C[1], r0)
            fder = _dot(C[2], r0) + _dot(C[1], C[1])
            if fder <= 0:
                break
            nt = min(t1, max(t0, t - fval / fder))
            if abs(nt - t) < 1e-15 * (1 + abs(t)):
                t = nt
                break
            t = nt
        C = curve_derivs(cid, t, nc_int, nc_knots, nc_poles)
        at_end = t <= t0 or t >= t1
        P[0], P[1], P[2] = C[0, 0], C[0, 1], C[0, 2]
    d2 = (P[0] - q[0]) ** 2 + (P[1] - q[1]) ** 2 + (P[2] - q[2]) ** 2
    return d2, P, at_end


# ---------------------------------------------------------------------------- one point


@njit(cache=True, _nrt=False)
def _d2(p, xyz, i):
    return (p[0] - xyz[i, 0]) ** 2 + (p[1] - xyz[i, 1]) ** 2 + (p[2] - xyz[i, 2]) ** 2


@njit(cache=True, _nrt=False)
def _box_d2(q, box, f):
    d2 = 0.0
    for c in range(3):
        lo, hi = box[f, c], box[f, 3 + c]
        if q[c] < lo:
            d2 += (lo - q[c]) ** 2
        elif q[c] > hi:
            d2 += (q[c] - hi) ** 2
    return d2


@njit(cache=True)
def normal_at(f, p, surf, nurbs):
    """Outward normal of face f's surface at a point p lying on it."""
    if surf.kind[f] == NURBS:
        ok, u, v, P, n, e, cl = nurbs_foot(f, p, surf.uv, surf.sgn, nurbs)
        return n
    P = np.empty(3)
    n = np.empty(3)
    canonical_foot(f, p, surf, P, n)
    return n


@njit(cache=True, inline="always")
def project_one(q, cand, out_P, out_n, tmp, surf, trim, edges, nurbs):
    """One point, over the candidate faces cand (all of them, or those of its index cell),
    its nearest point and normal written into out_P, out_n; tmp is a data.Scratch.
    Returns (e, face, support, flag)."""
    # every array is taken out of its tuple once, and the loops index: each reference numba
    # makes (a field, an iterator, a view) costs an atomic increment and decrement, which
    # were two thirds of this kernel's time
    lb, inside_f, P, n = tmp.lb, tmp.inside, tmp.P, tmp.n
    kind, box, uv, sgn = surf.kind, surf.box, surf.uv, surf.sgn
    face_edge_start, face_edges, edge_box = edges.face_edge_start, edges.face_edges, edges.box
    nc = len(cand)
    first, first_lb = cand[0], 1e300
    for m in range(nc):
        f = cand[m]
        lb[f] = _box_d2(q, box, f)
        inside_f[f] = False
        if lb[f] < first_lb:
            first, first_lb = f, lb[f]
    best = 1e300
    best_e = 0.0
    best_f = -1
    best_support = 0
    best_edge = -1
    amb_min = 1e300  # smallest foot distance^2 among faces whose in-face answer is uncertain
    # pass 1: interior feet (cheap, and usually the answer): the nearest box first, for a
    # tight bound at once, then the boxes holding q, then the rest the bound lets through
    for sweep in range(3):
        for m in range(nc):
            f = cand[m]
            if sweep == 0:
                if f != first:
                    continue
            elif f == first or (sweep == 1) != (lb[f] == 0.0) or lb[f] > best:
                continue
            interior = False
            amb = False
            e = 0.0
            if kind[f] == NURBS:
                ok, u, v, Pn, nn, e, clamped = nurbs_foot(f, q, uv, sgn, nurbs)
                if ok and not clamped:
                    interior, amb = in_face(f, u, v, uv, trim)
                    for c in range(3):
                        P[c] = Pn[c]
                        n[c] = nn[c]
                elif not ok:
                    # Newton did not settle (a degenerate parametrisation, the apex): the face
                    # might hold a nearer point than its boundary, no nearer than its box;
                    # OCC decides if that could beat the final answer
                    amb = True
                    e = math.sqrt(lb[f])
            else:
                ok, u, v, e = canonical_foot(f, q, surf, P, n)
                if ok:
                    interior, amb = in_face(f, u, v, uv, trim)
            if amb:
                amb_min = min(amb_min, e * e)
            if interior:
                inside_f[f] = True  # its boundary is no nearer than this foot
            if interior and e * e < best:
                best, best_e, best_f, best_support, best_edge = e * e, e, f, FACE, -1
                for c in range(3):
                    out_P[c] = P[c]
                    out_n[c] = n[c]
    # pass 2: boundary edges of the faces that could still be nearer, each edge pruned by its box
    for m in range(nc):
        f = cand[m]
        if lb[f] > best or inside_f[f]:
            continue
        for j in range(face_edge_start[f], face_edge_start[f + 1]):
            ei = face_edges[j]
            if _box_d2(q, edge_box, ei) > best:
                continue
            d2, Pe, at_end = edge_nearest(ei, q, edges, nurbs)
            if d2 < best:
                best, best_f, best_edge = d2, f, ei
                best_support = VERTEX if at_end else EDGE
                for c in range(3):
                    out_P[c] = Pe[c]
    flag = 0
    if amb_min <= best * (1 + 1e-9) + 1e-18:
        flag = FLAG_UV_BAND
    if best_support != FACE:
        # sign by the edge pseudo-normal: the outward normals of its faces at P, summed
        ei = best_edge
        nsum = np.zeros(3)
        for side in range(2):
            g = edges.faces[ei, side]
            if g < 0:
                continue
            nn = normal_at(g, out_P, surf, nurbs)
            for c in range(3):
                nsum[c] += nn[c]
        L = math.sqrt(_dot(nsum, nsum))
        dist = math.sqrt(best)
        proj = 0.0
        for c in range(3):
            proj += (q[c] - out_P[c]) * nsum[c]
        if best_support == VERTEX:
            # at a vertex: its angle-weighted pseudo-normal
            vert_xyz, vert_pn = edges.vert_xyz, edges.vert_pn
            v0, v1 = edges.verts[ei, 0], edges.verts[ei, 1]
            vi = v0 if _d2(out_P, vert_xyz, v0) <= _d2(out_P, vert_xyz, v1) else v1
            proj = 0.0
            for c in range(3):
                nsum[c] = vert_pn[vi, c]
                proj += (q[c] - out_P[c]) * nsum[c]
            L = math.sqrt(_dot(nsum, nsum))
        if L < 1e-9 or (dist > 0 and abs(proj) < 1e-9 * L * dist):
            flag = max(flag, FLAG_VERTEX)
        for c in range(3):
            out_n[c] = nsum[c] / L if L > 0 else 0.0
        best_e = dist if proj >= 0 else -dist
    return best_e, best_f, best_support, flag


@njit(parallel=True, cache=True)
def project_many(points, index, surf, trim, edges, nurbs):
    """Every point: first over the faces of its index cell (index: a data.Index whose grid
    is x0, y0, cell, nx, ny, reach; see cells.cell_lists), then, when the answer found is
    farther than reach (or the point is off the index), over all the faces."""
    n = points.shape[0]
    e = np.empty(n)
    P = np.empty((n, 3))
    N = np.empty((n, 3))
    face = np.empty(n, np.int64)
    support = np.empty(n, np.int8)
    flag = np.empty(n, np.int8)
    chunk = 4096
    nchunks = (n + chunk - 1) // chunk
    F = len(surf.kind)
    grid, index_start, index_faces = index.grid, index.start, index.members
    x0, y0, cell, nx, ny, reach = grid[0], grid[1], grid[2], int(grid[3]), int(grid[4]), grid[5]
    for c in prange(nchunks):
        tmp = Scratch(np.empty(F), np.zeros(F, np.bool_), np.empty(3), np.empty(3))
        all_faces = np.arange(F)
        for i in range(c * chunk, min(n, (c + 1) * chunk)):
            q = points[i]
            done = False
            ci = int(math.floor((q[0] - x0) / cell)) if q[0] == q[0] else -1
            cj = int(math.floor((q[1] - y0) / cell)) if q[1] == q[1] else -1
            if 0 <= ci < nx and 0 <= cj < ny:
                k = cj * nx + ci
                if index_start[k + 1] > index_start[k]:
                    cand = index_faces[index_start[k] : index_start[k + 1]]
                    ei, fi, si, fl = project_one(q, cand, P[i], N[i], tmp, surf, trim, edges, nurbs)
                    done = fi >= 0 and abs(ei) <= reach
            if not done:
                ei, fi, si, fl = project_one(q, all_faces, P[i], N[i], tmp, surf, trim, edges, nurbs)
            e[i] = ei
            face[i] = fi
            support[i] = si
            flag[i] = fl
    return e, P, N, face, support, flag
