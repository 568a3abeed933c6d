"""Drop-cutter contacts with the faces' interiors (numba): the ball tangent to a face, i.e. the
vertical line against the face's offset surface, in closed form for planes, cylinders
(r +- R), cones, spheres (r +- R) and tori with a vertical axis (a quadratic in z), bracketed
numerically for a tilted torus, by Newton on (S + R n)_xy = q for NURBS; the foot must lie
inside the face (the exact in-face test). The constants shared by every contact kind are
here too. See kernels/drop.py for edges, vertices and the index.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cad.kinds import CONE, CYLINDER, NURBS, PLANE, SPHERE, TORUS
from service.geometry.kernels.nurbs import surface_derivs
from service.geometry.kernels.project import wrap_period
from service.geometry.kernels.trim import in_face_tol

NEG = -1e300
TORUS_SAMPLES = 256  # samples of a tilted torus's offset along the line before bisection
VERTICAL = 1.0 - 1e-12  # |axis_z| above which a line or axis counts as vertical
# a foot this close to a trimming segment, relative to the face's UV extent, is on the
# boundary: a vertical line through an edge (R = 0) meets both faces there, and the feet
# found to round-off (1e-11) must not fall outside both
ON_BOUNDARY = 1e-10
# a contact where the centre is less than this above the contact point (its normal within
# 2e-7 of horizontal for R = 5) does not stop the ball: it slides past, tangent (the ball in
# the 2R slot touches both rims at its equator). Ignoring one lets the ball into the solid
# by GRAZE^2 / 2R at most (1e-13 mm)
GRAZE = 1e-6
# a concave cylinder of radius R to this much fits the ball exactly: its offset is its axis,
# met only by the vertical lines through it (the 2R slot: the ball gets to its bottom there)
EXACT_FIT = 1e-9


# ---------------------------------------------------------------------------- faces


@njit(cache=True)
def quadratic_roots(a, b, c):
    """Real roots (r_hi, r_lo, count) of a t^2 + b t + c = 0, robust to cancellation."""
    if abs(a) < 1e-14 * (abs(b) + abs(c) + 1e-300):
        if abs(b) < 1e-300:
            return 0.0, 0.0, 0
        t = -c / b
        return t, t, 1
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return 0.0, 0.0, 0
    s = math.sqrt(disc)
    qv = -0.5 * (b + s) if b >= 0.0 else -0.5 * (b - s)
    t1 = qv / a
    t2 = c / qv if qv != 0.0 else t1
    return max(t1, t2), min(t1, t2), 2


@njit(cache=True)
def accept(f, u, v, uv, trim):
    on = ON_BOUNDARY * (1.0 + uv[f, 1] - uv[f, 0] + uv[f, 3] - uv[f, 2])
    inside, amb = in_face_tol(f, u, v, uv, trim, on * on)
    # 1 inside; 2 ambiguous: within the sampling band (< 1e-3 in UV) of a curved trim, where
    # the face's tangent contact differs from the boundary's by second order, on the high
    # side (the caller settles it on the exact distance); 0 outside
    if amb:
        return 2
    return 1 if inside else 0


@njit(cache=True)
def _frame_coords(f, frame, px, py, pz):
    o, X, Y, Z = frame[f, 0], frame[f, 1], frame[f, 2], frame[f, 3]
    dx, dy, dz = px - o[0], py - o[1], pz - o[2]
    return (dx * X[0] + dy * X[1] + dz * X[2], dx * Y[0] + dy * Y[1] + dz * Y[2], dx * Z[0] + dy * Z[1] + dz * Z[2])


@njit(cache=True)
def face_drop(f, qx, qy, R, P, surf, trim, nurbs, seed_off):
    """Highest centre height over (qx, qy) of a ball tangent to face f's interior, or NEG;
    the contact point is written into P."""
    kind, frame, prm, sgn = surf.kind, surf.frame, surf.prm, surf.sgn
    uv = surf.uv
    k = kind[f]
    if k == NURBS:
        return _nurbs_drop(f, qx, qy, R, P, surf, trim, nurbs, seed_off)
    o, Z = frame[f, 0], frame[f, 3]
    s = sgn[f]
    best = NEG
    if k == PLANE:
        nx, ny, nz = s * Z[0], s * Z[1], s * Z[2]
        if not _up(nz, R):
            return NEG
        # (C - o - R n) . n = 0 on the line C = (qx, qy, z)
        z = o[2] + (R - (qx - o[0]) * nx - (qy - o[1]) * ny) / nz
        px, py, pz = qx - R * nx, qy - R * ny, z - R * nz
        u, v, _ = _frame_coords(f, frame, px, py, pz)
        acc = accept(f, u, v, uv, trim)
        if acc:
            P[0], P[1], P[2], P[3] = px, py, pz, (1.0 if acc == 2 else 0.0)
            P[4], P[5], P[6] = nx, ny, nz
            return z
        return NEG
    # the line relative to the frame origin: w(t) = (wx, wy, t), t = z - o_z
    wx, wy = qx - o[0], qy - o[1]
    A = wx * wx + wy * wy
    kk = wx * Z[0] + wy * Z[1]  # w . Z = kk + t Z_z
    Zz = Z[2]
    if k == CYLINDER or k == CONE or k == SPHERE or (k == TORUS and abs(Zz) >= VERTICAL):
        if k == CYLINDER:
            if abs(Zz) >= VERTICAL:
                return NEG  # a vertical cylinder is met only along its edges
            r = prm[f, 0]
            rp = r + s * R
            if abs(rp) <= EXACT_FIT:
                return _on_axis(f, qx, qy, R, P, surf, trim)
            if rp <= 0.0:
                return NEG
            t_hi, t_lo, nr = quadratic_roots(1.0 - Zz * Zz, -2.0 * kk * Zz, A - kk * kk - rp * rp)
        elif k == CONE:
            r0, al = prm[f, 0], prm[f, 1]
            T = math.tan(al)
            rp = r0 + s * R / math.cos(al)
            # |w|^2 - (w.Z)^2 = (rp + T (w.Z))^2
            a_ = 1.0 - Zz * Zz - T * T * Zz * Zz
            b_ = -2.0 * kk * Zz - 2.0 * (rp + T * kk) * T * Zz
            c_ = A - kk * kk - (rp + T * kk) ** 2
            t_hi, t_lo, nr = quadratic_roots(a_, b_, c_)
        elif k == SPHERE:
            rp = prm[f, 0] + s * R
            if rp <= 0.0:
                return NEG
            # |w|^2 = rp^2 with w_z = t - (the frame origin is the centre)
            t_hi, t_lo, nr = quadratic_roots(1.0, 0.0, A - rp * rp)
        else:  # torus with a vertical axis: the meridian distance is constant on the line
            Rm, rm = prm[f, 0], prm[f, 1]
            rp = rm + s * R
            if rp <= 0.0:
                return NEG
            rho = math.sqrt(max(0.0, A - kk * kk))
            dr = rho - Rm
            hh = rp * rp - dr * dr
            if hh < 0.0:
                return NEG
            hs = math.sqrt(hh)
            # w . Z = kk + t Zz = +-hs
            t_hi, t_lo, nr = (hs - kk) / Zz, (-hs - kk) / Zz, 2
            if t_hi < t_lo:
                t_hi, t_lo = t_lo, t_hi
        for which in range(nr):
            t = t_hi if which == 0 else t_lo
            z = o[2] + t
            if z <= best:
                continue
            ok, px, py, pz, u, v, nx, ny, nz = canonical_contact(f, k, qx, qy, z, R, surf)
            acc = accept(f, u, v, uv, trim) if ok else 0
            if acc:
                best = z
                P[0], P[1], P[2], P[3] = px, py, pz, (1.0 if acc == 2 else 0.0)
                P[4], P[5], P[6] = nx, ny, nz
        return best
    # tilted torus: sign changes of the offset torus's implicit function along the line
    Rm, rm = prm[f, 0], prm[f, 1]
    rp = rm + s * R
    if rp <= 0.0:
        return NEG
    reach = Rm + rp
    t0, t1 = -reach - 1e-9, reach + 1e-9
    prev_t = t1
    prev_g = _torus_g(t1, A, kk, Zz, Rm, rp)
    for i in range(1, TORUS_SAMPLES + 1):
        t = t1 - (t1 - t0) * i / TORUS_SAMPLES
        g = _torus_g(t, A, kk, Zz, Rm, rp)
        if (g > 0.0) != (prev_g > 0.0):
            a_t, b_t, ga = prev_t, t, prev_g
            for _ in range(100):
                m = 0.5 * (a_t + b_t)
                gm = _torus_g(m, A, kk, Zz, Rm, rp)
                if (gm > 0.0) == (ga > 0.0):
                    a_t, ga = m, gm
                else:
                    b_t = m
            z = o[2] + 0.5 * (a_t + b_t)
            ok, px, py, pz, u, v, nx, ny, nz = canonical_contact(f, k, qx, qy, z, R, surf)
            acc = accept(f, u, v, uv, trim) if ok else 0
            if z > best and acc:
                best = z
                P[0], P[1], P[2], P[3] = px, py, pz, (1.0 if acc == 2 else 0.0)
                P[4], P[5], P[6] = nx, ny, nz
                return best  # scanned from the top: the first valid root is the highest
        prev_t, prev_g = t, g
    return best


@njit(cache=True)
def _on_axis(f, qx, qy, R, P, surf, trim):
    """Concave cylinder of radius R: the ball centred on the axis point over (qx, qy), if
    the line passes within EXACT_FIT of the axis, touching the lowest line of the face."""
    frame, uv, uper = surf.frame, surf.uv, surf.uper
    o, X, Y, Z = frame[f, 0], frame[f, 1], frame[f, 2], frame[f, 3]
    hx, hy = Z[0], Z[1]
    L2 = hx * hx + hy * hy
    if L2 < 1e-24:
        return NEG
    lam = ((qx - o[0]) * hx + (qy - o[1]) * hy) / L2  # the axis point over q, in XY
    cx, cy, cz = o[0] + lam * Z[0], o[1] + lam * Z[1], o[2] + lam * Z[2]
    if (cx - qx) ** 2 + (cy - qy) ** 2 > EXACT_FIT * EXACT_FIT:
        return NEG
    # straight below the axis, across it: -z without its component along the axis
    ex, ey, ez = Z[2] * Z[0], Z[2] * Z[1], Z[2] * Z[2] - 1.0
    Le = math.sqrt(ex * ex + ey * ey + ez * ez)
    ex, ey, ez = ex / Le, ey / Le, ez / Le
    px, py, pz = cx + R * ex, cy + R * ey, cz + R * ez
    ax = (px - o[0]) * X[0] + (py - o[1]) * X[1] + (pz - o[2]) * X[2]
    ay = (px - o[0]) * Y[0] + (py - o[1]) * Y[1] + (pz - o[2]) * Y[2]
    u = wrap_period(math.atan2(ay, ax), uv[f, 0] - 1e-12, uper[f])
    v = (px - o[0]) * Z[0] + (py - o[1]) * Z[1] + (pz - o[2]) * Z[2]
    acc = accept(f, u, v, uv, trim)
    if acc:
        P[0], P[1], P[2], P[3] = px, py, pz, (1.0 if acc == 2 else 0.0)
        P[4], P[5], P[6] = -ex, -ey, -ez
        return cz
    return NEG


@njit(cache=True)
def _up(nz, R):
    """A contact of outward normal z-component nz stops a ball coming down (see GRAZE)."""
    return nz > 1e-12 and (R == 0.0 or R * nz >= GRAZE)


@njit(cache=True)
def _torus_g(t, A, kk, Zz, Rm, rp):
    h = kk + t * Zz
    rho = math.sqrt(max(0.0, A + t * t - h * h))
    return (rho - Rm) ** 2 + h * h - rp * rp


@njit(cache=True)
def canonical_contact(f, k, qx, qy, z, R, surf):
    """The foot p = C - R n of a centre C on the offset of canonical face f, its (u, v), and
    whether the outward normal there faces up (a contact from above)."""
    frame, prm, s, uv, uper, vper = surf.frame, surf.prm, surf.sgn[f], surf.uv, surf.uper, surf.vper
    o, X, Y, Z = frame[f, 0], frame[f, 1], frame[f, 2], frame[f, 3]
    wx, wy, wz = qx - o[0], qy - o[1], z - o[2]
    h = wx * Z[0] + wy * Z[1] + wz * Z[2]
    ax, ay = wx * X[0] + wy * X[1] + wz * X[2], wx * Y[0] + wy * Y[1] + wz * Y[2]
    rho = math.sqrt(ax * ax + ay * ay)
    if k == SPHERE:
        d = math.sqrt(rho * rho + h * h)
        if d < 1e-300:
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        ex, ey, ez = wx / d, wy / d, wz / d
        nx, ny, nz = s * ex, s * ey, s * ez
        px, py, pz = qx - R * nx, qy - R * ny, z - R * nz
        u = wrap_period(math.atan2(ay, ax), uv[f, 0] - 1e-12, uper[f])
        v = math.asin(max(-1.0, min(1.0, h / d)))
        return _up(nz, R), px, py, pz, u, v, nx, ny, nz
    if rho < 1e-300:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    cu, su = ax / rho, ay / rho
    ex = cu * X[0] + su * Y[0]
    ey = cu * X[1] + su * Y[1]
    ez = cu * X[2] + su * Y[2]
    u = wrap_period(math.atan2(ay, ax), uv[f, 0] - 1e-12, uper[f])
    if k == CYLINDER:
        nx, ny, nz = s * ex, s * ey, s * ez
        px, py, pz = qx - R * nx, qy - R * ny, z - R * nz
        return _up(nz, R), px, py, pz, u, h, nx, ny, nz
    if k == CONE:
        r0, al = prm[f, 0], prm[f, 1]
        sa, ca = math.sin(al), math.cos(al)
        nx, ny, nz = s * (ca * ex - sa * Z[0]), s * (ca * ey - sa * Z[1]), s * (ca * ez - sa * Z[2])
        px, py, pz = qx - R * nx, qy - R * ny, z - R * nz
        hp = (px - o[0]) * Z[0] + (py - o[1]) * Z[1] + (pz - o[2]) * Z[2]
        v = hp / ca
        if rho - (r0 + s * R / ca + math.tan(al) * h) > 1e-9 * (1.0 + rho) or r0 + v * sa < -1e-12:
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0  # a root on the other nappe
        return _up(nz, R), px, py, pz, u, v, nx, ny, nz
    # torus: the tube centre on the meridian towards C
    Rm = prm[f, 0]
    a, b = rho - Rm, h
    t = math.sqrt(a * a + b * b)
    if t < 1e-300:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    ca, sb = a / t, b / t
    nx, ny, nz = s * (ca * ex + sb * Z[0]), s * (ca * ey + sb * Z[1]), s * (ca * ez + sb * Z[2])
    px, py, pz = qx - R * nx, qy - R * ny, z - R * nz
    v = wrap_period(math.atan2(b, a), uv[f, 2] - 1e-12, vper[f])
    return _up(nz, R), px, py, pz, u, v, nx, ny, nz


@njit(cache=True)
def _offset_point(sid, u, v, sg, R, nurbs):
    """S + R n_out at (u, v), with the Jacobian of its x, y and the normal (n=0 where
    undefined): (ok, ox, oy, oz, j11, j12, j21, j22, nx, ny, nz)."""
    D = surface_derivs(sid, u, v, nurbs.s_int, nurbs.s_knots, nurbs.s_poles)
    Su, Sv = D[1, 0], D[0, 1]
    N = np.cross(Su, Sv)
    L = math.sqrt(N[0] * N[0] + N[1] * N[1] + N[2] * N[2])
    if L < 1e-14:
        return False, D[0, 0, 0], D[0, 0, 1], D[0, 0, 2], Su[0], Sv[0], Su[1], Sv[1], 0.0, 0.0, 0.0
    nh = N / L  # unit natural normal; its derivatives (N_u - nh (nh . N_u)) / L
    Nu = np.cross(D[2, 0], Sv) + np.cross(Su, D[1, 1])
    Nv = np.cross(D[1, 1], Sv) + np.cross(Su, D[0, 2])
    n = sg * nh
    nu = sg * (Nu - nh * (nh[0] * Nu[0] + nh[1] * Nu[1] + nh[2] * Nu[2])) / L
    nv = sg * (Nv - nh * (nh[0] * Nv[0] + nh[1] * Nv[1] + nh[2] * Nv[2])) / L
    return (
        True,
        D[0, 0, 0] + R * n[0],
        D[0, 0, 1] + R * n[1],
        D[0, 0, 2] + R * n[2],
        Su[0] + R * nu[0],
        Sv[0] + R * nv[0],
        Su[1] + R * nu[1],
        Sv[1] + R * nv[1],
        n[0],
        n[1],
        n[2],
    )


@njit(cache=True)
def _nurbs_drop(f, qx, qy, R, P, surf, trim, nurbs, seed_off):
    """Newton on (S + R n)_xy = q from the two seeds whose offset lies nearest in XY."""
    sid, uv = nurbs.surf_id[f], surf.uv
    u0, u1, v0, v1 = uv[f, 0], uv[f, 1], uv[f, 2], uv[f, 3]
    K = seed_off.shape[1]
    b1, b2, i1, i2 = 1e300, 1e300, -1, -1
    for i in range(K):
        d2 = (seed_off[f, i, 2] - qx) ** 2 + (seed_off[f, i, 3] - qy) ** 2
        if d2 < b1:
            b2, i2 = b1, i1
            b1, i1 = d2, i
        elif d2 < b2:
            b2, i2 = d2, i
    sg = surf.sgn[f]
    best = NEG
    for attempt in range(2):
        si = i1 if attempt == 0 else i2
        if si < 0:
            break
        u, v = seed_off[f, si, 0], seed_off[f, si, 1]
        ok, ox, oy, oz, a, b, c, d, nx, ny, nz = _offset_point(sid, u, v, sg, R, nurbs)
        res = math.hypot(ox - qx, oy - qy)
        done = False
        for _ in range(40):
            if res < 1e-11:
                done = True
                break
            det = a * d - b * c
            if not ok or abs(det) < 1e-300:
                break
            rx, ry = ox - qx, oy - qy
            du = -(d * rx - b * ry) / det
            dv = -(-c * rx + a * ry) / det
            # on a bound of the box with Newton heading out past it: the tangency lies
            # beyond this face (its edge or its neighbour holds the contact)
            mu, mv = 1e-9 * (u1 - u0), 1e-9 * (v1 - v0)
            if (
                (u <= u0 + mu and u + du < u0 - mu)
                or (u >= u1 - mu and u + du > u1 + mu)
                or (v <= v0 + mv and v + dv < v0 - mv)
                or (v >= v1 - mv and v + dv > v1 + mv)
            ):
                break
            lam = 1.0
            moved = False
            for _ls in range(12):
                nu_ = min(u1, max(u0, u + lam * du))
                nv_ = min(v1, max(v0, v + lam * dv))
                ok2, ox2, oy2, oz2, a2, b2_, c2, d2_, nx2, ny2, nz2 = _offset_point(sid, nu_, nv_, sg, R, nurbs)
                r2 = math.hypot(ox2 - qx, oy2 - qy)
                if ok2 and r2 < res:
                    u, v, ok, ox, oy, oz, a, b, c, d, nx, ny, nz, res = (
                        nu_,
                        nv_,
                        ok2,
                        ox2,
                        oy2,
                        oz2,
                        a2,
                        b2_,
                        c2,
                        d2_,
                        nx2,
                        ny2,
                        nz2,
                        r2,
                    )
                    moved = True
                    break
                lam *= 0.5
            if not moved:
                done = res < 1e-9
                break
        if done and _up(nz, R) and oz > best:
            acc = accept(f, u, v, uv, trim)
            if acc:
                best = oz
                P[0], P[1], P[2], P[3] = ox - R * nx, oy - R * ny, oz - R * nz, (1.0 if acc == 2 else 0.0)
                P[4], P[5], P[6] = nx, ny, nz
                break
    return best


@njit(parallel=True, cache=True)
def offset_seeds(R, sgn, nurbs):
    """(F, K, 5): per NURBS face, its seed grid's (u, v) and offset point S + R n."""
    surf_id, ns_seed = nurbs.surf_id, nurbs.s_seed
    F = len(surf_id)
    K = ns_seed.shape[1] if ns_seed.shape[0] else 0
    out = np.zeros((F, K, 5))
    for f in prange(F):
        sid = surf_id[f]
        if sid < 0:
            continue
        for i in range(K):
            u, v = ns_seed[sid, i, 0], ns_seed[sid, i, 1]
            ok, ox, oy, oz, a, b, c, d, nx, ny, nz = _offset_point(sid, u, v, sgn[f], R, nurbs)
            if not ok:
                ox = oy = 1e300  # no normal (an apex, a collapsed isoline): Newton cannot start there
            out[f, i, 0], out[f, i, 1], out[f, i, 2], out[f, i, 3], out[f, i, 4] = u, v, ox, oy, oz
    return out
