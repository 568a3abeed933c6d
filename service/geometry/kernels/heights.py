"""Nominal heights: the highest point where a vertical line meets the solid (numba).

Canonical faces: roots of the signed distance to the untrimmed surface along the line
(closed-form foot, sign changes bracketed on a fine sampling of the face's height range,
then bisection to round-off); NURBS faces: Newton on S(u, v)_xy = (x, y). Each root counts
only if its (u, v) is inside the face (the exact in-face test of the projection kernel).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cad.kinds import NURBS, PLANE
from service.geometry.kernels.ball_drop_faces import ON_BOUNDARY
from service.geometry.kernels.nurbs import surface_derivs
from service.geometry.kernels.project import canonical_foot
from service.geometry.kernels.trim import in_face_tol


@njit(cache=True)
def _on2(f, uv):
    on = ON_BOUNDARY * (1.0 + uv[f, 1] - uv[f, 0] + uv[f, 3] - uv[f, 2])
    return on * on


@njit(cache=True)
def _e_at(f, x, y, z, surf, P, n):
    q = np.array([x, y, z])
    ok, u, v, e = canonical_foot(f, q, surf, P, n)
    return ok, u, v, e


@njit(cache=True)
def _nurbs_vertical(f, x, y, uv, nurbs):
    sid = nurbs.surf_id[f]
    ns_int, ns_knots, ns_poles = nurbs.s_int, nurbs.s_knots, nurbs.s_poles
    seeds = nurbs.s_seed[sid]
    best, bi = 1e300, 0
    for i in range(seeds.shape[0]):
        d2 = (seeds[i, 2] - x) ** 2 + (seeds[i, 3] - y) ** 2
        if d2 < best:
            best, bi = d2, i
    u, v = seeds[bi, 0], seeds[bi, 1]
    u0, u1, v0, v1 = uv[f, 0], uv[f, 1], uv[f, 2], uv[f, 3]
    for _ in range(60):
        D = surface_derivs(sid, u, v, ns_int, ns_knots, ns_poles)
        rx, ry = D[0, 0, 0] - x, D[0, 0, 1] - y
        a, b, c, d = D[1, 0, 0], D[0, 1, 0], D[1, 0, 1], D[0, 1, 1]
        det = a * d - b * c
        if abs(det) < 1e-300:
            return False, 0.0, u, v, D
        du = -(d * rx - b * ry) / det
        dv = -(-c * rx + a * ry) / det
        nu_, nv_ = min(u1, max(u0, u + du)), min(v1, max(v0, v + dv))
        step = abs(nu_ - u) + abs(nv_ - v)
        u, v = nu_, nv_
        if step < 1e-15 * (1 + abs(u) + abs(v)):
            break
    D = surface_derivs(sid, u, v, ns_int, ns_knots, ns_poles)
    ok = abs(D[0, 0, 0] - x) < 1e-9 and abs(D[0, 0, 1] - y) < 1e-9
    return ok, D[0, 0, 2], u, v, D


@njit(parallel=True, cache=True)
def nominal_heights(xs, ys, surf, trim, nurbs, step):
    """For each grid point: (z of the highest point of the solid on its vertical line or
    -inf, the face there or -1, the outward normal's z there, uncertain flag)."""
    kind, frame, sgn, box, uv = surf.kind, surf.frame, surf.sgn, surf.box, surf.uv
    nx, ny = len(xs), len(ys)
    zn = np.full((ny, nx), -np.inf)
    fn = np.full((ny, nx), -1, np.int64)
    nz = np.zeros((ny, nx))
    amb_out = np.zeros((ny, nx), np.bool_)
    F = len(kind)
    for j in prange(ny):
        P = np.empty(3)
        n = np.empty(3)
        y = ys[j]
        for i in range(nx):
            x = xs[i]
            for f in range(F):
                if x < box[f, 0] - 1e-9 or x > box[f, 3] + 1e-9 or y < box[f, 1] - 1e-9 or y > box[f, 4] + 1e-9:
                    continue
                if box[f, 5] <= zn[j, i]:
                    continue
                if kind[f] == NURBS:
                    ok, z, u, v, D = _nurbs_vertical(f, x, y, uv, nurbs)
                    if not ok:
                        continue
                    inside, amb = in_face_tol(f, u, v, uv, trim, _on2(f, uv))
                    if inside and z > zn[j, i]:
                        N0 = D[1, 0, 1] * D[0, 1, 2] - D[1, 0, 2] * D[0, 1, 1]
                        N1 = D[1, 0, 2] * D[0, 1, 0] - D[1, 0, 0] * D[0, 1, 2]
                        N2 = D[1, 0, 0] * D[0, 1, 1] - D[1, 0, 1] * D[0, 1, 0]
                        L = math.sqrt(N0 * N0 + N1 * N1 + N2 * N2)
                        zn[j, i], fn[j, i] = z, f
                        nz[j, i] = sgn[f] * N2 / L if L > 0 else 0.0
                        amb_out[j, i] = amb
                    continue
                if kind[f] == PLANE:
                    Zx, Zy, Zz = frame[f, 3, 0], frame[f, 3, 1], frame[f, 3, 2]
                    if abs(Zz) < 1e-12:
                        continue  # a vertical plane holds no highest point but on its edges
                    o = frame[f, 0]
                    z = o[2] - (Zx * (x - o[0]) + Zy * (y - o[1])) / Zz
                    ok, u, v, e = _e_at(f, x, y, z, surf, P, n)
                    inside, amb = in_face_tol(f, u, v, uv, trim, _on2(f, uv))
                    if inside and z > zn[j, i]:
                        zn[j, i], fn[j, i], nz[j, i], amb_out[j, i] = z, f, n[2], amb
                    continue
                # canonical curved faces: sign changes of e along the line, from the top down
                z_hi, z_lo = box[f, 5] + 1e-7, max(box[f, 2] - 1e-7, zn[j, i])
                if z_hi <= z_lo:
                    continue
                ns = max(2, int(math.ceil((z_hi - z_lo) / step)))
                ok1, u1, v1, e1 = _e_at(f, x, y, z_hi, surf, P, n)
                for k in range(1, ns + 1):
                    z2 = z_hi - (z_hi - z_lo) * k / ns
                    ok2, u2, v2, e2 = _e_at(f, x, y, z2, surf, P, n)
                    if ok1 and ok2 and (e1 > 0) != (e2 > 0):
                        a_z, b_z, ea = z_hi - (z_hi - z_lo) * (k - 1) / ns, z2, e1
                        for _ in range(80):
                            mz = 0.5 * (a_z + b_z)
                            okm, um, vm, em = _e_at(f, x, y, mz, surf, P, n)
                            if (em > 0) == (ea > 0):
                                a_z, ea = mz, em
                            else:
                                b_z = mz
                        zr = 0.5 * (a_z + b_z)
                        okr, ur, vr, er = _e_at(f, x, y, zr, surf, P, n)
                        inside, amb = in_face_tol(f, ur, vr, uv, trim, _on2(f, uv))
                        if inside and zr > zn[j, i]:
                            zn[j, i], fn[j, i], nz[j, i], amb_out[j, i] = zr, f, n[2], amb
                            break
                    ok1, e1 = ok2, e2
    return zn, fn, nz, amb_out
