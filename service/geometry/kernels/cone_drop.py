"""Drop-cutter of a tapered ball mill or a drill on the exact faces (numba), built on the
ball's (`kernels.ball_drop.drop_one`) and on the flat end's circle search (`kernels.flat_drop`).

The tool's lower surface above its tip, at ρ from the axis (service.toolpath.cutters): the
tip ball's, radius rt, up to ρ_t = rt cos α; then the cone of half-angle α, h = h_t +
k (ρ - ρ_t), k = 1 / tan α, up to the end of the flutes (ρ_max, L = h(ρ_max)). A drill is
the cone from the axis (rt = 0). Lowered from above, the tool and what stands above it
within ρ_max sweep everything over its lower surface, so it stops at

    tip = max over the points q of the solid within ρ_max of the axis of z_q - h(ρ_q).

Where that maximum is reached, q is

- under the tip ball (ρ_q <= ρ_t): the ball's own drop-cutter gives F_rt - rt, at least
  every such value and at most the tip (the ball lies inside the tool); a drill's "ball"
  is its point: the solid's height on the axis;
- on the rim (ρ_q = ρ_max): the solid's highest point on that circle, minus L — the flat
  end's circle search (`circle_max`) on the solid's height field;
- at a vertex, or on an edge: along a straight edge z - h(ρ) is concave (linear, minus h —
  convex and nondecreasing — of the convex distance), one golden-section search; a
  horizontal segment or circle at its point nearest the axis; a curved edge by short
  pieces, as the bull-nose's (`kernels.flat_drop`);
- inside a face, under the cone: a critical point of z - kρ on the face, where its outward
  normal is (-cos α u, sin α), u the unit vector from the axis to q. On a cylinder or a
  cone these are on the generators whose normal has n_z = ±sin α (at most four), at the
  point whose normal points at the axis (a 2 × 2 linear solve); on a sphere, four points
  in the vertical plane through the axis and the centre; on a torus with a vertical axis,
  eight. A plane has none: where its slope is the cone's, its maximum reaches its edges,
  the rim or the ball. On a NURBS patch whose normals reach the cone's slope: the highest
  local maxima of z - h(ρ) over a grid of the patch's points (kept with the tool), each
  climbed (Newton where the Hessian is negative definite, the gradient elsewhere, never
  down); a patch whose normals stay away from it (by more than cone_drop.SLOPE_MARGIN) has
  none.

Every candidate is a point of the solid evaluated exactly, so each bounds the tip from
below, and the list holds the maximiser: the highest is the answer. (On a NURBS patch, a
maximum narrower than the grid's step could be missed, and the tool then stops lower;
`tool_clearance` is the twin that would see it.) A tilted torus is refused when the tool is
set up (service.geometry.cone_drop).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cad.kinds import CONE, CYLINDER, NURBS, SPHERE, T_CORNER, T_H_T, T_REACH, T_RHO_T, T_SLOPE, TORUS
from service.geometry.kernels.ball_drop import NEG, edge_xyz
from service.geometry.kernels.ball_drop_faces import accept, canonical_contact
from service.geometry.kernels.flat_drop import (
    GOLD,
    MK_ARC,
    MK_CURVE,
    MK_LINE,
    MK_SEG,
    RIM_GRAZE,
    STEEP,
    circle_max,
    corner_ball,
    highest_within,
    mark_xy,
)
from service.geometry.kernels.nurbs import surface_derivs
from service.geometry.kernels.trim import in_face

MK_FACE = 5  # mark row: kind, face index, the face's top z, a NURBS patch's grid (-1: none)
NURBS_REFINE = 3  # a patch's grid maxima refined by Newton
NEWTON_STEPS = 60
BOX = 12  # a cone mark: a flat_drop mark (MK_ROW), then its XY box x0 y0 x1 y1
CM_ROW = BOX + 4
# the tool row's fields (service.toolpath.cutters.Tool.row)


@njit(cache=True)
def profile(rho, tool):
    """h(ρ): the lower surface above the tip; inf past ρ_max."""
    rt, rho_t, h_t, k, rho_max = tool[T_CORNER], tool[T_RHO_T], tool[T_H_T], tool[T_SLOPE], tool[T_REACH]
    if rho > rho_max:
        return math.inf
    if rho <= rho_t:
        return rt - math.sqrt(max(0.0, rt * rt - rho * rho))
    return h_t + k * (rho - rho_t)


@njit(cache=True)
def _value(z, d, tool):
    """The tip a point of the solid at height z, d from the axis, holds the tool at (NEG out of
    reach: past the rim, or within RIM_GRAZE of it — a wall flush with the tool's side lets it
    slide, as a flat end's)."""
    if d > tool[T_REACH] - RIM_GRAZE:
        return NEG
    return z - profile(d, tool)


@njit(cache=True)
def _value_ext(z, d, tool):
    """_value continued past the rim by a steep fall (one continuous function to search)."""
    rho_max = tool[T_REACH] - RIM_GRAZE
    if d > rho_max:
        return z - profile(rho_max, tool) - STEEP * (d - rho_max)
    return z - profile(d, tool)


@njit(cache=True)
def _line_best(mk, qx, qy, tool):
    """(value, t): the highest tip a sloped straight edge holds: z(t) - h(d(t)) is concave."""
    ax, ay, az, bx, by, bz = mk[1], mk[2], mk[3], mk[4], mk[5], mk[6]
    dx, dy = bx - ax, by - ay
    fx, fy = ax - qx, ay - qy
    A = dx * dx + dy * dy
    reach = tool[T_REACH] - RIM_GRAZE
    C = fx * fx + fy * fy - reach * reach
    if A <= 1e-300:
        return _value(max(az, bz), math.sqrt(fx * fx + fy * fy), tool), 0.0
    B = 2 * (fx * dx + fy * dy)
    disc = B * B - 4 * A * C
    if disc < 0:
        return NEG, 0.0
    sq = math.sqrt(disc)
    lo, hi = max(0.0, (-B - sq) / (2 * A)), min(1.0, (-B + sq) / (2 * A))
    if lo > hi:
        return NEG, 0.0
    a0, b0 = lo, hi
    for _ in range(90):
        if hi - lo < 1e-13:
            break
        m1, m2 = lo + GOLD * (hi - lo), hi - GOLD * (hi - lo)
        v1 = _value_ext(az + m1 * (bz - az), math.hypot(fx + m1 * dx, fy + m1 * dy), tool)
        v2 = _value_ext(az + m2 * (bz - az), math.hypot(fx + m2 * dx, fy + m2 * dy), tool)
        if v1 >= v2:
            hi = m2
        else:
            lo = m1
    best, bt = NEG, 0.0
    for t in (a0, b0, 0.5 * (lo + hi)):
        v = _value(az + t * (bz - az), math.hypot(fx + t * dx, fy + t * dy), tool)
        if v > best:
            best, bt = v, t
    return best, bt


@njit(cache=True)
def _curve_best(mk, qx, qy, tool, edges, nurbs):
    """(value, x, y, z): the highest tip a short piece of a curved edge holds (golden section
    on its parameter, and its ends)."""
    ei, lo, hi = int(mk[1]), mk[2], mk[3]
    m1, m2 = hi - (1 - GOLD) * (hi - lo), lo + (1 - GOLD) * (hi - lo)
    x, y, z = edge_xyz(ei, m1, edges, nurbs)
    f1 = _value_ext(z, math.hypot(x - qx, y - qy), tool)
    x, y, z = edge_xyz(ei, m2, edges, nurbs)
    f2 = _value_ext(z, math.hypot(x - qx, y - qy), tool)
    tol = 1e-12 * max(1.0, abs(lo) + abs(hi))
    for _ in range(100):
        if hi - lo < tol:
            break
        if f1 >= f2:
            hi, m2, f2 = m2, m1, f1
            m1 = hi - (1 - GOLD) * (hi - lo)
            x, y, z = edge_xyz(ei, m1, edges, nurbs)
            f1 = _value_ext(z, math.hypot(x - qx, y - qy), tool)
        else:
            lo, m1, f1 = m1, m2, f2
            m2 = lo + (1 - GOLD) * (hi - lo)
            x, y, z = edge_xyz(ei, m2, edges, nurbs)
            f2 = _value_ext(z, math.hypot(x - qx, y - qy), tool)
    best, bx, by, bz = NEG, 0.0, 0.0, 0.0
    for t in (mk[2], mk[3], 0.5 * (lo + hi)):
        x, y, z = edge_xyz(ei, t, edges, nurbs)
        v = _value(z, math.hypot(x - qx, y - qy), tool)
        if v > best:
            best, bx, by, bz = v, x, y, z
    return best, bx, by, bz


@njit(cache=True)
def _slopes(rho, tool):
    """h'(ρ), h''(ρ) of the profile (the tip ball's, then the cone's)."""
    rt, rho_t = tool[T_CORNER], tool[T_RHO_T]
    if rho <= rho_t and rt > 0.0:
        q = max(rt * rt - rho * rho, 1e-300)
        return rho / math.sqrt(q), rt * rt / (q * math.sqrt(q))
    return tool[T_SLOPE], 0.0


@njit(cache=True)
def _g(sid, u, v, qx, qy, tool, nurbs):
    """z - h(ρ) at the patch's point (u, v) (NEG past the rim)."""
    D = surface_derivs(sid, u, v, nurbs.s_int, nurbs.s_knots, nurbs.s_poles)
    return _value(D[0, 0, 2], math.hypot(D[0, 0, 0] - qx, D[0, 0, 1] - qy), tool)


@njit(cache=True)
def _nurbs_newton(sid, u, v, bounds, qx, qy, tool, nurbs):
    """(u, v) from a grid maximum of g = S_z - h(|S_xy - q|) on the patch, by ascent: Newton's
    step where the Hessian is negative definite, the gradient's elsewhere, each halved until g
    rises (so g never falls, and the steps end at a maximum or on the patch's box)."""
    u0, u1, v0, v1 = bounds
    span = max(u1 - u0, v1 - v0)
    for _ in range(NEWTON_STEPS):
        D = surface_derivs(sid, u, v, nurbs.s_int, nurbs.s_knots, nurbs.s_poles)
        wx, wy = D[0, 0, 0] - qx, D[0, 0, 1] - qy
        d = math.hypot(wx, wy)
        if d < 1e-9 or d > tool[T_REACH]:
            break
        g0 = D[0, 0, 2] - profile(d, tool)
        h1, h2 = _slopes(d, tool)
        Su, Sv, Suu, Suv, Svv = D[1, 0], D[0, 1], D[2, 0], D[1, 1], D[0, 2]
        au, av = (wx * Su[0] + wy * Su[1]) / d, (wx * Sv[0] + wy * Sv[1]) / d  # the distance's gradient
        duu = (Su[0] * Su[0] + Su[1] * Su[1] + wx * Suu[0] + wy * Suu[1] - au * au) / d
        duv = (Su[0] * Sv[0] + Su[1] * Sv[1] + wx * Suv[0] + wy * Suv[1] - au * av) / d
        dvv = (Sv[0] * Sv[0] + Sv[1] * Sv[1] + wx * Svv[0] + wy * Svv[1] - av * av) / d
        gu, gv = Su[2] - h1 * au, Sv[2] - h1 * av
        guu = Suu[2] - h2 * au * au - h1 * duu
        guv = Suv[2] - h2 * au * av - h1 * duv
        gvv = Svv[2] - h2 * av * av - h1 * dvv
        det = guu * gvv - guv * guv
        if det > 0.0 and guu < 0.0:  # a maximum's neighbourhood: Newton
            su = -(gvv * gu - guv * gv) / det
            sv = -(guu * gv - guv * gu) / det
        else:  # up the gradient, a twentieth of the patch at first
            gn = math.hypot(gu, gv)
            if gn < 1e-300:
                break
            su, sv = gu / gn * span / 20, gv / gn * span / 20
        t = 1.0
        moved = False
        for _ in range(50):
            nu_, nv_ = min(max(u + t * su, u0), u1), min(max(v + t * sv, v0), v1)
            if _g(sid, nu_, nv_, qx, qy, tool, nurbs) > g0:
                moved = True
                break
            t *= 0.5
        if not moved:
            break
        step = abs(nu_ - u) + abs(nv_ - v)
        u, v = nu_, nv_
        if step < 1e-14:
            break
    return u, v


@njit(cache=True)
def _nurbs_best(f, slot, qx, qy, tool, best, grids, surf, trim, nurbs, out):
    """The highest tip a NURBS patch holds (above best; else best), its point and normal in
    out[:6]: the grid's points in the patch, and its highest local maxima refined."""
    G = grids.shape[1]
    reach = tool[T_REACH] - RIM_GRAZE
    val = np.full((G, G), NEG)
    for i in range(G):
        for j in range(G):
            p = grids[slot, i, j]
            if p[5] > 0.0:
                d = math.hypot(p[2] - qx, p[3] - qy)
                if d <= reach:
                    val[i, j] = p[4] - profile(d, tool)
    picks = np.full(NURBS_REFINE, -1)
    for i in range(G):
        for j in range(G):
            g = val[i, j]
            if g <= NEG:
                continue
            top = True
            for di in range(-1, 2):
                for dj in range(-1, 2):
                    a, b = i + di, j + dj
                    if (di or dj) and 0 <= a < G and 0 <= b < G and val[a, b] > g:
                        top = False
            if not top:
                continue
            lo = 0
            for s in range(1, NURBS_REFINE):
                if picks[s] < 0 or (
                    picks[lo] >= 0 and val[picks[s] // G, picks[s] % G] < val[picks[lo] // G, picks[lo] % G]
                ):
                    lo = s
            if picks[lo] < 0 or val[picks[lo] // G, picks[lo] % G] < g:
                picks[lo] = i * G + j
    sid = int(nurbs.surf_id[f])
    bounds = (surf.uv[f, 0], surf.uv[f, 1], surf.uv[f, 2], surf.uv[f, 3])
    for s in range(NURBS_REFINE):
        if picks[s] < 0:
            continue
        p = grids[slot, picks[s] // G, picks[s] % G]
        for refine in range(2):  # the grid's point itself, then its refinement
            u, v = (p[0], p[1]) if refine == 0 else _nurbs_newton(sid, p[0], p[1], bounds, qx, qy, tool, nurbs)
            D = surface_derivs(sid, u, v, nurbs.s_int, nurbs.s_knots, nurbs.s_poles)
            x, y, z = D[0, 0, 0], D[0, 0, 1], D[0, 0, 2]
            g = _value(z, math.hypot(x - qx, y - qy), tool)
            if g <= best or (refine == 1 and not accept(f, u, v, surf.uv, trim)):
                continue
            n = np.cross(D[1, 0], D[0, 1])
            L = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
            if L < 1e-300:
                continue
            sg = surf.sgn[f] / L
            best = g
            out[0], out[1], out[2], out[3], out[4], out[5] = x, y, z, sg * n[0], sg * n[1], sg * n[2]
    return best


@njit(cache=True)
def nurbs_grid(f, sid, G, uv, sgn, trim, nurbs):
    """(G, G, 6) u v x y z inside of face f's patch on a G × G grid of its UV box, and (G, G, 3)
    its outward unit normals (0 where undefined)."""
    grid = np.zeros((G, G, 6))
    normals = np.zeros((G, G, 3))
    u0, u1, v0, v1 = uv[f, 0], uv[f, 1], uv[f, 2], uv[f, 3]
    for i in range(G):
        u = u0 + (u1 - u0) * i / (G - 1)
        for j in range(G):
            v = v0 + (v1 - v0) * j / (G - 1)
            D = surface_derivs(sid, u, v, nurbs.s_int, nurbs.s_knots, nurbs.s_poles)
            grid[i, j, 0], grid[i, j, 1] = u, v
            grid[i, j, 2], grid[i, j, 3], grid[i, j, 4] = D[0, 0, 0], D[0, 0, 1], D[0, 0, 2]
            grid[i, j, 5] = 1.0 if in_face(f, u, v, uv, trim) else 0.0
            n = np.cross(D[1, 0], D[0, 1])
            L = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
            if L > 1e-12:
                normals[i, j, 0], normals[i, j, 1], normals[i, j, 2] = (
                    sgn[f] * n[0] / L,
                    sgn[f] * n[1] / L,
                    sgn[f] * n[2] / L,
                )
    return grid, normals


@njit(cache=True)
def _angles(A, B, c, out, n):
    """Append to out the u in [0, 2π) with A cos u + B sin u = c; the new count."""
    M = math.hypot(A, B)
    if M < 1e-12 or abs(c) > M:
        return n
    ph, w = math.atan2(B, A), math.acos(min(1.0, c / M))
    out[n], out[n + 1] = ph + w, ph - w
    return n + (1 if w == 0.0 else 2)


@njit(cache=True)
def _face_points(f, qx, qy, sa, ca, surf, out):
    """The candidate points (count, written in out (8, 3)) of face f inside which the cone's
    contact can lie: see the module's docstring."""
    k = surf.kind[f]
    o, X, Y, Z = surf.frame[f, 0], surf.frame[f, 1], surf.frame[f, 2], surf.frame[f, 3]
    n = 0
    if k == SPHERE or k == TORUS:
        wx, wy = qx - o[0], qy - o[1]
        d = math.hypot(wx, wy)
        wx, wy = (wx / d, wy / d) if d > 1e-12 else (1.0, 0.0)
        for s1 in (1.0, -1.0):
            for s2 in (1.0, -1.0):
                if k == SPHERE:
                    r = surf.prm[f, 0]
                    out[n, 0], out[n, 1], out[n, 2] = (
                        o[0] + s1 * r * ca * wx,
                        o[1] + s1 * r * ca * wy,
                        o[2] + s2 * r * sa,
                    )
                    n += 1
                else:  # a vertical axis (the others are refused): the tube's points of n_z = ±sin α
                    Rm, rm = surf.prm[f, 0], surf.prm[f, 1]
                    for s3 in (1.0, -1.0):
                        w = Rm + s2 * rm * ca
                        out[n, 0], out[n, 1] = o[0] + s1 * w * wx, o[1] + s1 * w * wy
                        out[n, 2] = o[2] + s3 * rm * sa * Z[2]
                        n += 1
        return n
    if k != CYLINDER and k != CONE:
        return 0
    us = np.empty(4)
    m = 0
    beta = surf.prm[f, 1] if k == CONE else 0.0
    sb, cb = math.sin(beta), math.cos(beta)
    for c in (sa, -sa):  # n_z of the radial-side normal cos β e(u) - sin β Z, either orientation
        m = _angles(X[2], Y[2], (c + sb * Z[2]) / cb, us, m)
    r0 = surf.prm[f, 0]
    for i in range(m):
        cu, su = math.cos(us[i]), math.sin(us[i])
        ex, ey, ez = cu * X[0] + su * Y[0], cu * X[1] + su * Y[1], cu * X[2] + su * Y[2]
        nx, ny = cb * ex - sb * Z[0], cb * ey - sb * Z[1]
        # the generator Q0 + v D; its normal, constant along it, points at the axis at v
        q0x, q0y, q0z = o[0] + r0 * ex, o[1] + r0 * ey, o[2] + r0 * ez
        Dx, Dy, Dz = sb * ex + cb * Z[0], sb * ey + cb * Z[1], sb * ez + cb * Z[2]
        det = Dx * ny - Dy * nx
        if abs(det) < 1e-12:
            continue
        v = ((qx - q0x) * ny - (qy - q0y) * nx) / det
        out[n, 0], out[n, 1], out[n, 2] = q0x + v * Dx, q0y + v * Dy, q0z + v * Dz
        n += 1
    return n


@njit(cache=True)
def cone_drop_one(qx, qy, tool, stop, P, best_P, args_t, args_0, marks, mindex, rindex, grids, sa, ca):
    """The tip height of the tool over q (NEG: nothing under it); best_P[:3] the contact,
    best_P[3:6] the solid's outward normal there. With stop < 1e300 (reachability), returns as
    soon as a tip above stop is found."""
    rt, rho_max = tool[T_CORNER], tool[T_REACH]
    L = profile(rho_max, tool)
    surf = args_t[2]
    # the tip ball (a drill: its point)
    z, it = corner_ball(qx, qy, rt, NEG, 1e300, P, args_t)
    best = NEG
    if z > NEG:
        best = z - rt
        best_P[:3] = P[:3]
        best_P[3:6] = P[4:7]
    if best > stop:
        return best
    grid, start, members = mindex.grid, mindex.start, mindex.members
    i = int(math.floor((qx - grid[0]) / grid[2]))
    j = int(math.floor((qy - grid[1]) / grid[2]))
    pts = np.empty((8, 3))
    if 0 <= i < int(grid[3]) and 0 <= j < int(grid[4]):
        c = j * int(grid[3]) + i
        for m in range(start[c], start[c + 1]):
            mk = marks[members[m]]
            kind = int(mk[0])
            bx = max(mk[BOX] - qx, 0.0, qx - mk[BOX + 2])  # the mark's XY box
            by = max(mk[BOX + 1] - qy, 0.0, qy - mk[BOX + 3])
            dbox = math.sqrt(bx * bx + by * by)
            if dbox > rho_max:
                continue
            if kind == MK_FACE:
                top = mk[2]
            elif kind == MK_CURVE:
                top = mk[4]
            elif kind == MK_LINE:
                top = max(mk[3], mk[6])
            elif kind == MK_ARC:
                top = mk[10]
            elif kind == MK_SEG:
                top = mk[5]
            else:
                top = mk[3]
            if top - profile(dbox, tool) <= best:
                continue  # nothing of it can stand higher
            if kind == MK_FACE:
                f = int(mk[1])
                kf = surf.kind[f]
                if kf == NURBS:
                    best = _nurbs_best(f, int(mk[3]), qx, qy, tool, best, grids, surf, args_t[3], args_t[5], best_P)
                    if best > stop:
                        return best
                    continue
                np_ = _face_points(f, qx, qy, sa, ca, surf, pts)
                for e in range(np_):
                    x, y, zq = pts[e, 0], pts[e, 1], pts[e, 2]
                    v = _value(zq, math.hypot(x - qx, y - qy), tool)
                    if v <= best:
                        continue
                    ok, _, _, _, u, w, nx, ny, nz = canonical_contact(f, kf, x, y, zq, 0.0, surf)
                    if ok and accept(f, u, w, surf.uv, args_t[3]):
                        best = v
                        best_P[0], best_P[1], best_P[2] = x, y, zq
                        best_P[3], best_P[4], best_P[5] = nx, ny, nz
                continue
            if kind == MK_LINE:
                v, t = _line_best(mk, qx, qy, tool)
                x, y, zq = mk[1] + t * (mk[4] - mk[1]), mk[2] + t * (mk[5] - mk[2]), mk[3] + t * (mk[6] - mk[3])
            elif kind == MK_CURVE:
                v, x, y, zq = _curve_best(mk, qx, qy, tool, args_t[4], args_t[5])
            else:
                x, y, zq = mark_xy(mk, qx, qy)
                v = _value(zq, math.hypot(x - qx, y - qy), tool)
            if v > best:
                best = v
                best_P[0], best_P[1], best_P[2] = x, y, zq
                # the tool's own normal there, reversed: the cone's or the tip ball's
                d = math.hypot(x - qx, y - qy)
                ux, uy = ((x - qx) / d, (y - qy) / d) if d > 0 else (0.0, 0.0)
                if d > tool[T_RHO_T] or rt == 0.0:
                    best_P[3], best_P[4], best_P[5] = -ca * ux, -ca * uy, sa
                else:
                    best_P[3], best_P[4], best_P[5] = (qx - x) / rt, (qy - y) / rt, (v + rt - zq) / rt
            if best > stop:
                return best
    # the rim: only where something within ρ_max stands high enough (the 0-ball's items per
    # cell, highest box first)
    indexed, top = highest_within(qx, qy, rindex, args_0[1].box, rho_max)
    if not indexed or top - L <= best:
        return best
    B = np.full(9, np.nan)
    rim = circle_max(qx, qy, rho_max, 0.0, stop + L, best + L, P, B, args_0) - L
    if rim > best and not math.isnan(B[0]):
        best = rim
        best_P[0], best_P[1], best_P[2] = B[0], B[1], B[2]
        best_P[3], best_P[4], best_P[5] = B[4], B[5], B[6]
    return best


@njit(parallel=True, cache=True)
def _cone_lines(xs, ys, stops, tool, index_t, items_t, index_0, items_0, surf, trim, edges, nurbs, marks, mindex,
                rindex, grids):  # fmt: skip
    n = len(xs)
    z = np.empty(n)
    P = np.full((n, 3), np.nan)
    N = np.full((n, 3), np.nan)
    k = tool[T_SLOPE]
    ca = k / math.sqrt(1.0 + k * k)  # cos α, k = 1 / tan α
    sa = 1.0 / math.sqrt(1.0 + k * k)
    chunk = min(256, max(1, n // 8))
    for ch in prange((n + chunk - 1) // chunk):
        Pt = np.zeros(7)
        B = np.full(6, np.nan)
        args_t = (index_t, items_t, surf, trim, edges, nurbs)
        args_0 = (index_0, items_0, surf, trim, edges, nurbs)
        for q in range(ch * chunk, min(n, (ch + 1) * chunk)):
            B[:] = np.nan
            z[q] = cone_drop_one(
                xs[q], ys[q], tool, stops[q], Pt, B, args_t, args_0, marks, mindex, rindex, grids, sa, ca
            )
            P[q, 0], P[q, 1], P[q, 2] = B[0], B[1], B[2]
            N[q, 0], N[q, 1], N[q, 2] = B[3], B[4], B[5]
    return z, P, N


def cone_drop_many(xs, ys, stops, tool, args_t, args_0, marks, mindex, rindex, grids):
    """Per line: the tip height (NaN: nothing under the tool), the contact point and the
    solid's outward normal there."""
    z, P, N = _cone_lines(xs, ys, stops, tool, *args_t[:2], *args_0[:2], *args_t[2:], marks, mindex, rindex, grids)
    return np.where(z > NEG, z, np.nan), P, N
