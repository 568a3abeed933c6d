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


@njit(cache=True, _nrt=False)
def _basis_into(span, t, p, knots, k0, nd, w, o):
    """basis_ders computed in w from offset o on (its tables one after the other: ndu, left,
    right, a, ders); returns the offset of ders, (nd + 1, p + 1) row-major. The same
    arithmetic as A2.3, without the five arrays each evaluation allocated (allocations were
    most of a Newton step's time on a B-spline face)."""
    p1 = p + 1
    ndu, left = o, o + p1 * p1
    right = left + p1
    a = right + p1
    ders = a + 2 * p1
    for k in range(o, ders + (nd + 1) * p1):
        w[k] = 0.0
    w[ndu] = 1.0
    for j in range(1, p + 1):
        w[left + j] = t - knots[k0 + span + 1 - j]
        w[right + j] = knots[k0 + span + j] - t
        saved = 0.0
        for r in range(j):
            w[ndu + j * p1 + r] = w[right + r + 1] + w[left + j - r]
            d_jr = w[ndu + j * p1 + r]
            temp = w[ndu + r * p1 + j - 1] / d_jr if d_jr != 0.0 else 0.0
            w[ndu + r * p1 + j] = saved + w[right + r + 1] * temp
            saved = w[left + j - r] * temp
        w[ndu + j * p1 + j] = saved
    for j in range(p + 1):
        w[ders + j] = w[ndu + j * p1 + p]
    for r in range(p + 1):
        s1, s2 = 0, 1
        w[a] = 1.0
        for k in range(1, nd + 1):
            d = 0.0
            rk, pk = r - k, p - k
            if r >= k:
                den = w[ndu + (pk + 1) * p1 + rk]
                w[a + s2 * p1] = w[a + s1 * p1] / den if den != 0.0 else 0.0
                d = w[a + s2 * p1] * w[ndu + rk * p1 + pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = k - 1 if r - 1 <= pk else p - r
            for j in range(j1, j2 + 1):
                den = w[ndu + (pk + 1) * p1 + rk + j]
                w[a + s2 * p1 + j] = (w[a + s1 * p1 + j] - w[a + s1 * p1 + j - 1]) / den if den != 0.0 else 0.0
                d += w[a + s2 * p1 + j] * w[ndu + (rk + j) * p1 + pk]
            if r <= pk:
                den = w[ndu + (pk + 1) * p1 + r]
                w[a + s2 * p1 + k] = -w[a + s1 * p1 + k - 1] / den if den != 0.0 else 0.0
                d += w[a + s2 * p1 + k] * w[ndu + r * p1 + pk]
            w[ders + k * p1 + r] = d
            s1, s2 = s2, s1
    r = p
    for k in range(1, nd + 1):
        for j in range(p + 1):
            w[ders + k * p1 + j] *= r
        r *= p - k
    return ders


@njit(cache=True, _nrt=False)
def _bezier_basis_into(t, p, a, b, nd, w, o):
    """_basis_into for a knot vector of one span [a, b] (p + 1 knots at each end): the
    Bernstein polynomials of s = (t - a) / (b - a) and their derivatives, in the same layout,
    without a division per term (the butterfly's and the ruled faces' patches are single
    Bezier patches, and the general recurrence was most of their evaluation)."""
    p1 = p + 1
    tab, ders = o, o + p1 * p1  # tab[q p1 + i]: B_i^q(s), degrees q = 0..p
    h = 1.0 / (b - a)
    s = (t - a) * h
    r = 1.0 - s
    w[tab] = 1.0
    for q in range(1, p1):
        prev, row = tab + (q - 1) * p1, tab + q * p1
        w[row] = r * w[prev]
        for i in range(1, q):
            w[row + i] = r * w[prev + i] + s * w[prev + i - 1]
        w[row + q] = s * w[prev + q - 1]
    for i in range(p1):
        w[ders + i] = w[tab + p * p1 + i]
    if nd >= 1:  # dB_i^p/dt = p h (B_{i-1}^{p-1} - B_i^{p-1})
        row = tab + (p - 1) * p1
        for i in range(p1):
            lo = w[row + i - 1] if i >= 1 else 0.0
            hi = w[row + i] if i <= p - 1 else 0.0
            w[ders + p1 + i] = p * h * (lo - hi)
    if nd >= 2:  # d2B_i^p/dt2 = p (p - 1) h^2 (B_{i-2}^{p-2} - 2 B_{i-1}^{p-2} + B_i^{p-2})
        row = tab + (p - 2) * p1
        for i in range(p1):
            b2 = w[row + i - 2] if i >= 2 else 0.0
            b1 = w[row + i - 1] if 1 <= i <= p - 1 else 0.0
            b0 = w[row + i] if i <= p - 2 else 0.0
            w[ders + 2 * p1 + i] = p * (p - 1) * h * h * (b2 - 2.0 * b1 + b0)
    return ders


@njit(cache=True, _nrt=False)
def _basis_size(p, nd):
    return (p + 1) * (p + 1) + 4 * (p + 1) + (nd + 1) * (p + 1)


@njit(cache=True)
def surface_derivs(sid, u, v, ns_int, ns_knots, ns_poles):
    """out[k, l] = d^(k+l) S / du^k dv^l for k + l <= 2 (rational quotient rule)."""
    pu, pv, nu, nv = ns_int[sid, 0], ns_int[sid, 1], ns_int[sid, 2], ns_int[sid, 3]
    ku0, kv0, p0 = ns_int[sid, 4], ns_int[sid, 5], ns_int[sid, 6]
    su = find_span(nu - 1, pu, u, ns_knots, ku0)
    sv = find_span(nv - 1, pv, v, ns_knots, kv0)
    du = min(2, pu)
    dv = min(2, pv)
    # one work array: both bases, then the homogeneous sums A (3, 3, 4): x w, y w, z w, w
    nbu = _basis_size(pu, du)
    wk = np.empty(nbu + _basis_size(pv, dv) + 36)
    if nu == pu + 1 and ns_knots[ku0] == ns_knots[ku0 + pu] and ns_knots[ku0 + nu] == ns_knots[ku0 + nu + pu]:
        # one span, clamped: a Bezier patch in u
        Nu = _bezier_basis_into(u, pu, ns_knots[ku0], ns_knots[ku0 + nu], du, wk, 0)
    else:
        Nu = _basis_into(su, u, pu, ns_knots, ku0, du, wk, 0)
    if nv == pv + 1 and ns_knots[kv0] == ns_knots[kv0 + pv] and ns_knots[kv0 + nv] == ns_knots[kv0 + nv + pv]:
        Nv = _bezier_basis_into(v, pv, ns_knots[kv0], ns_knots[kv0 + nv], dv, wk, nbu)
    else:
        Nv = _basis_into(sv, v, pv, ns_knots, kv0, dv, wk, nbu)
    A = nbu + _basis_size(pv, dv)
    for k in range(36):
        wk[A + k] = 0.0
    for k in range(du + 1):
        for l in range(dv + 1):
            if k + l > 2:
                continue
            for i in range(pu + 1):
                for j in range(pv + 1):
                    idx = p0 + (su - pu + i) * nv + (sv - pv + j)
                    w = ns_poles[idx, 3]
                    b = wk[Nu + k * (pu + 1) + i] * wk[Nv + l * (pv + 1) + j]
                    at = A + (k * 3 + l) * 4
                    wk[at] += b * ns_poles[idx, 0] * w
                    wk[at + 1] += b * ns_poles[idx, 1] * w
                    wk[at + 2] += b * ns_poles[idx, 2] * w
                    wk[at + 3] += b * w
    out = np.zeros((3, 3, 3))
    # H[k, l, :] = wk[A + (3 k + l) 4 :][:4], the homogeneous sums of the (k, l) derivative
    h00, h10, h01, h20, h11, h02 = A, A + 12, A + 4, A + 24, A + 16, A + 8
    w00 = wk[h00 + 3]
    for c in range(3):
        S = wk[h00 + c] / w00
        Su = (wk[h10 + c] - wk[h10 + 3] * S) / w00
        Sv = (wk[h01 + c] - wk[h01 + 3] * S) / w00
        out[0, 0, c] = S
        out[1, 0, c] = Su
        out[0, 1, c] = Sv
        out[2, 0, c] = (wk[h20 + c] - 2 * wk[h10 + 3] * Su - wk[h20 + 3] * S) / w00
        out[1, 1, c] = (wk[h11 + c] - wk[h10 + 3] * Sv - wk[h01 + 3] * Su - wk[h11 + 3] * S) / w00
        out[0, 2, c] = (wk[h02 + c] - 2 * wk[h01 + 3] * Sv - wk[h02 + 3] * S) / w00
    return out


@njit(cache=True)
def curve_derivs(cid, t, nc_int, nc_knots, nc_poles):
    """out[k] = d^k C / dt^k, k <= 2."""
    p, n, k0, p0, _ = nc_int[cid]
    span = find_span(n - 1, p, t, nc_knots, k0)
    nd = min(2, p)
    nb = _basis_size(p, nd)
    wk = np.empty(nb + 12)
    N = _basis_into(span, t, p, nc_knots, k0, nd, wk, 0)
    A = wk[nb:].reshape((3, 4))
    A[:] = 0.0
    for k in range(nd + 1):
        for i in range(p + 1):
            idx = p0 + span - p + i
            w = nc_poles[idx, 3]
            Nki = wk[N + k * (p + 1) + i]
            A[k, 0] += Nki * nc_poles[idx, 0] * w
            A[k, 1] += Nki * nc_poles[idx, 1] * w
            A[k, 2] += Nki * nc_poles[idx, 2] * w
            A[k, 3] += Nki * w
    out = np.zeros((3, 3))
    for c in range(3):
        C = A[0, c] / A[0, 3]
        C1 = (A[1, c] - A[1, 3] * C) / A[0, 3]
        out[0, c] = C
        out[1, c] = C1
        out[2, c] = (A[2, c] - 2 * A[1, 3] * C1 - A[2, 3] * C) / A[0, 3]
    return out
