"""numba kernels of the reference toolpath generators: chord decimation along a pass, and
points and parametric normals of the exact faces on UV grids (the offset-surface method)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cad.kinds import CONE, CYLINDER, NURBS, PLANE, SPHERE
from service.geometry.kernels.nurbs import surface_derivs
from service.geometry.kernels.trim import in_face

MAX_RUN = 4096  # samples one chord may span (keeps the greedy scan linear in practice)


@njit(cache=True)
def decimate(t, z, keep, tol):
    """Greedy chord decimation of a pass z(t): the kept samples such that every dropped one
    lies within tol of the chord over it; samples with keep[i] are always kept (jumps).
    Returns a bool mask."""
    n = len(t)
    out = np.zeros(n, np.bool_)
    if n == 0:
        return out
    out[0] = True
    out[n - 1] = True
    i = 0
    while i < n - 1:
        j = i + 1
        best = j
        while j < n and j - i <= MAX_RUN:
            ok = True
            for k in range(i + 1, j):
                w = (t[k] - t[i]) / (t[j] - t[i])
                if abs(z[i] + w * (z[j] - z[i]) - z[k]) > tol:
                    ok = False
                    break
            if not ok:
                break
            best = j
            if keep[j]:
                break
            j += 1
        out[best] = True
        i = best
    return out


@njit(cache=True)
def face_point(f, u, v, surf, nurbs):
    """(point, Su x Sv) of face f's surface at (u, v): the parametric normal as the surface
    gives it, not oriented by the face."""
    kind, frame, prm = surf.kind, surf.frame, surf.prm
    P = np.empty(3)
    N = np.empty(3)
    k = kind[f]
    if k == NURBS:
        D = surface_derivs(nurbs.surf_id[f], u, v, nurbs.s_int, nurbs.s_knots, nurbs.s_poles)
        P[:] = D[0, 0]
        N[:] = np.cross(D[1, 0], D[0, 1])
        return P, N
    o, X, Y, Z = frame[f, 0], frame[f, 1], frame[f, 2], frame[f, 3]
    Su = np.empty(3)
    Sv = np.empty(3)
    cu, su = math.cos(u), math.sin(u)
    if k == PLANE:
        for c in range(3):
            P[c] = o[c] + u * X[c] + v * Y[c]
            Su[c], Sv[c] = X[c], Y[c]
    elif k == CYLINDER:
        r = prm[f, 0]
        for c in range(3):
            P[c] = o[c] + r * (cu * X[c] + su * Y[c]) + v * Z[c]
            Su[c] = r * (-su * X[c] + cu * Y[c])
            Sv[c] = Z[c]
    elif k == CONE:
        r0, a = prm[f, 0], prm[f, 1]
        rad = r0 + v * math.sin(a)
        for c in range(3):
            P[c] = o[c] + rad * (cu * X[c] + su * Y[c]) + v * math.cos(a) * Z[c]
            Su[c] = rad * (-su * X[c] + cu * Y[c])
            Sv[c] = math.sin(a) * (cu * X[c] + su * Y[c]) + math.cos(a) * Z[c]
    elif k == SPHERE:
        r = prm[f, 0]
        cv, sv = math.cos(v), math.sin(v)
        for c in range(3):
            P[c] = o[c] + r * cv * (cu * X[c] + su * Y[c]) + r * sv * Z[c]
            Su[c] = r * cv * (-su * X[c] + cu * Y[c])
            Sv[c] = -r * sv * (cu * X[c] + su * Y[c]) + r * cv * Z[c]
    else:  # torus
        Rm, r = prm[f, 0], prm[f, 1]
        cv, sv = math.cos(v), math.sin(v)
        for c in range(3):
            P[c] = o[c] + (Rm + r * cv) * (cu * X[c] + su * Y[c]) + r * sv * Z[c]
            Su[c] = (Rm + r * cv) * (-su * X[c] + cu * Y[c])
            Sv[c] = -r * sv * (cu * X[c] + su * Y[c]) + r * cv * Z[c]
    N[:] = np.cross(Su, Sv)
    return P, N


@njit(parallel=True, cache=True)
def sample_faces(fid, us, vs, surf, trim, nurbs):
    """Per (face, u, v) sample: the point, the unit parametric normal (0 where undefined)
    and whether (u, v) lies inside the face's trimming."""
    n = len(fid)
    P = np.empty((n, 3))
    N = np.zeros((n, 3))
    inside = np.zeros(n, np.bool_)
    for i in prange(n):
        f = fid[i]
        p, nn = face_point(f, us[i], vs[i], surf, nurbs)
        P[i] = p
        L = math.sqrt(nn[0] ** 2 + nn[1] ** 2 + nn[2] ** 2)
        if L > 1e-14:
            N[i] = nn / L
        ins, amb = in_face(f, us[i], vs[i], surf.uv, trim)
        inside[i] = ins or amb
    return P, N, inside
