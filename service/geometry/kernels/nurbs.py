"""NURBS evaluation (The NURBS Book, A2.1, A2.3, A4.4) for numba: curves and surfaces with
derivatives up to order 2, on the packed arrays of `cad.faces.FaceSet`."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def find_span(n, p, t, knots, k0):
    """Knot span index of t (0-based, into the knot vector starting at knots[k0])."""
    if t >= knots[k0 + n + 1]:
        return n
    if t <= knots[k0 + p]:
        return p
    lo, hi = p, n + 1
    mid = (lo + hi) // 2
    while t < knots[k0 + mid] or t >= knots[k0 + mid + 1]:
        if t < knots[k0 + mid]:
            hi = mid
        else:
            lo = mid
        mid = (lo + hi) // 2
    return mid


@njit(cache=True)
def basis_ders(span, t, p, knots, k0, nd):
    """ders[k, j]: k-th derivative of the p+1 non-zero basis functions at t."""
    ndu = np.zeros((p + 1, p + 1))
    left = np.zeros(p + 1)
    right = np.zeros(p + 1)
    ndu[0, 0] = 1.0
    for j in range(1, p + 1):
        left[j] = t - knots[k0 + span + 1 - j]
        right[j] = knots[k0 + span + j] - t
        saved = 0.0
        for r in range(j):
            ndu[j, r] = right[r + 1] + left[j - r]
            temp = ndu[r, j - 1] / ndu[j, r] if ndu[j, r] != 0.0 else 0.0
            ndu[r, j] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        ndu[j, j] = saved
    ders = np.zeros((nd + 1, p + 1))
    for j in range(p + 1):
        ders[0, j] = ndu[j, p]
    a = np.zeros((2, p + 1))
    for r in range(p + 1):
        s1, s2 = 0, 1
        a[0, 0] = 1.0
        for k in range(1, nd + 1):
            d = 0.0
            rk, pk = r - k, p - k
            if r >= k:
                a[s2, 0] = a[s1, 0] / ndu[pk + 1, rk] if ndu[pk + 1, rk] != 0.0 else 0.0
                d = a[s2, 0] * ndu[rk, pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = k - 1 if r - 1 <= pk else p - r
            for j in range(j1, j2 + 1):
                a[s2, j] = (a[s1, j] - a[s1, j - 1]) / ndu[pk + 1, rk + j] if ndu[pk + 1, rk + j] != 0.0 else 0.0
                d += a[s2, j] * ndu[rk + j, pk]
            if r <= pk:
                a[s2, k] = -a[s1, k - 1] / ndu[pk + 1, r] if ndu[pk + 1, r] != 0.0 else 0.0
                d += a[s2, k] * ndu[r, pk]
            ders[k, r] = d
            s1, s2 = s2, s1
    r = p
    for k in range(1, nd + 1):
        for j in range(p + 1):
            ders[k, j] *= r
        r *= p - k
    return ders


@njit(cache=True)
def surface_derivs(sid, u, v, ns_int, ns_knots, ns_poles):
    """out[k, l] = d^(k+l) S / du^k dv^l for k + l <= 2 (rational quotient rule)."""
    pu, pv, nu, nv, ku0, kv0, p0, _ = ns_int[sid]
    su = find_span(nu - 1, pu, u, ns_knots, ku0)
    sv = find_span(nv - 1, pv, v, ns_knots, kv0)
    du = min(2, pu)
    dv = min(2, pv)
    Nu = basis_ders(su, u, pu, ns_knots, ku0, du)
    Nv = basis_ders(sv, v, pv, ns_knots, kv0, dv)
    A = np.zeros((3, 3, 4))  # homogeneous: x w, y w, z w, w
    for k in range(du + 1):
        for l in range(dv + 1):
            if k + l > 2:
                continue
            for i in range(pu + 1):
                for j in range(pv + 1):
                    idx = p0 + (su - pu + i) * nv + (sv - pv + j)
                    w = ns_poles[idx, 3]
                    b = Nu[k, i] * Nv[l, j]
                    A[k, l, 0] += b * ns_poles[idx, 0] * w
                    A[k, l, 1] += b * ns_poles[idx, 1] * w
                    A[k, l, 2] += b * ns_poles[idx, 2] * w
                    A[k, l, 3] += b * w
    out = np.zeros((3, 3, 3))
    w00 = A[0, 0, 3]
    for c in range(3):
        S = A[0, 0, c] / w00
        Su = (A[1, 0, c] - A[1, 0, 3] * S) / w00
        Sv = (A[0, 1, c] - A[0, 1, 3] * S) / w00
        out[0, 0, c] = S
        out[1, 0, c] = Su
        out[0, 1, c] = Sv
        out[2, 0, c] = (A[2, 0, c] - 2 * A[1, 0, 3] * Su - A[2, 0, 3] * S) / w00
        out[1, 1, c] = (A[1, 1, c] - A[1, 0, 3] * Sv - A[0, 1, 3] * Su - A[1, 1, 3] * S) / w00
        out[0, 2, c] = (A[0, 2, c] - 2 * A[0, 1, 3] * Sv - A[0, 2, 3] * S) / w00
    return out


@njit(cache=True)
def curve_derivs(cid, t, nc_int, nc_knots, nc_poles):
    """out[k] = d^k C / dt^k, k <= 2."""
    p, n, k0, p0, _ = nc_int[cid]
    span = find_span(n - 1, p, t, nc_knots, k0)
    nd = min(2, p)
    N = basis_ders(span, t, p, nc_knots, k0, nd)
    A = np.zeros((3, 4))
    for k in range(nd + 1):
        for i in range(p + 1):
            idx = p0 + span - p + i
            w = nc_poles[idx, 3]
            A[k, 0] += N[k, i] * nc_poles[idx, 0] * w
            A[k, 1] += N[k, i] * nc_poles[idx, 1] * w
            A[k, 2] += N[k, i] * nc_poles[idx, 2] * w
            A[k, 3] += N[k, i] * w
    out = np.zeros((3, 3))
    for c in range(3):
        C = A[0, c] / A[0, 3]
        C1 = (A[1, c] - A[1, 3] * C) / A[0, 3]
        out[0, c] = C
        out[1, c] = C1
        out[2, c] = (A[2, c] - 2 * A[1, 3] * C1 - A[2, 3] * C) / A[0, 3]
    return out
