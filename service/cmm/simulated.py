"""The simulated deviation along a normal (paper §4.2, the CAM's share of a measured error):
where the line P + t·n, through a nominal point P along its outward normal n, meets the
surface the toolpath leaves — the boundary of the material that the swept balls did not
remove — computed exactly from the capsules (each segment swept by a ball of radius R)
instead of along the vertical as the Z-buffer does.

    P not in any capsule:  e_s = the least t > 0 at which the line enters one (excess), +inf
                           when none is met within `reach` (uncut there)
    P in a capsule:        e_s = −(the least s > 0 at which P − s·n is in none) (a gouge),
                           −inf when deeper than `reach`

`simulated_deviation` finds the intervals of t inside each capsule in closed form (a
quadratic for the cylinder, one for each end ball) and merges them; its slow twin
`simulated_deviation_reference` bisects membership sampled along the line.
"""

from __future__ import annotations

import numpy as np

REACH = 5.0  # mm: how far along the line the machined surface is looked for


def _ball(o: np.ndarray, u: np.ndarray, c: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """t interval (lo, hi; lo > hi when empty) of o + t u inside the balls of centres c (m, 3);
    o and u one line (3,) or one per ball (m, 3)."""
    w = o - c
    b = (w * u).sum(axis=1)
    disc = b * b - ((w * w).sum(axis=1) - r * r)
    s = np.sqrt(np.maximum(disc, 0.0))
    lo, hi = -b - s, -b + s
    empty = disc < 0
    lo[empty], hi[empty] = 1.0, -1.0
    return lo, hi


def _cylinder(o: np.ndarray, u: np.ndarray, a: np.ndarray, b: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """t interval of o + t u inside the finite cylinders of axes a→b (m, 3), radius r: the
    quadratic across the axis, clipped to the slab between the end planes."""
    ab = b - a
    L2 = (ab * ab).sum(axis=1)
    L2s = np.where(L2 > 0, L2, 1.0)
    w = o - a
    wd, ud = (w * ab).sum(axis=1), (ab * u).sum(axis=1)
    wu = w - (wd / L2s)[:, None] * ab  # w and u across the axis
    uu = u - (ud / L2s)[:, None] * ab
    A = (uu * uu).sum(axis=1)
    B = (wu * uu).sum(axis=1)
    C = (wu * wu).sum(axis=1) - r * r
    # across: all t when the line runs along the axis inside, else the quadratic's roots
    par = A < 1e-14
    disc = B * B - A * C
    s = np.sqrt(np.maximum(disc, 0.0))
    As = np.where(par, 1.0, A)
    lo = np.where(par, np.where(C <= 0, -np.inf, 1.0), (-B - s) / As)
    hi = np.where(par, np.where(C <= 0, np.inf, -1.0), (-B + s) / As)
    miss = ~par & (disc < 0)
    lo[miss], hi[miss] = 1.0, -1.0
    # along: 0 <= (o + t u − a)·ab <= L²
    inside_slab = (wd >= 0) & (wd <= L2)
    flat = np.abs(ud) <= 1e-15
    uds = np.where(flat, 1.0, ud)
    s0, s1 = -wd / uds, (L2 - wd) / uds
    slab_lo = np.where(flat, np.where(inside_slab, -np.inf, np.inf), np.minimum(s0, s1))
    slab_hi = np.where(flat, np.where(inside_slab, np.inf, -np.inf), np.maximum(s0, s1))
    lo, hi = np.maximum(lo, slab_lo), np.minimum(hi, slab_hi)
    degenerate = L2 <= 0  # a zero-length segment: its end balls are the capsule
    lo[degenerate], hi[degenerate] = 1.0, -1.0
    return lo, hi


def _surface(iv: np.ndarray, reach: float) -> float:
    """e_s from the intervals along one line (module docstring)."""
    if not len(iv):
        return np.inf
    iv = iv[np.argsort(iv[:, 0])]
    inside = (iv[:, 0] <= 0.0) & (iv[:, 1] >= 0.0)
    if not inside.any():
        after = iv[iv[:, 0] > 0.0, 0]
        return float(after.min()) if len(after) and after.min() <= reach else np.inf
    # P is cut: go down (−t) through the union of the intervals that reach below 0 — the
    # connected run, in the order of their starts, from one holding 0 to the first gap
    down = -iv[:, ::-1]  # intervals of s = −t
    down = down[down[:, 1] >= 0.0]
    down = down[np.argsort(down[:, 0], kind="stable")]
    reach_so_far = np.maximum.accumulate(down[:, 1])
    gap = np.nonzero(down[1:, 0] > reach_so_far[:-1] + 1e-15)[0]
    s_end = float(reach_so_far[gap[0]] if len(gap) else reach_so_far[-1])
    return -s_end if s_end <= reach else -np.inf


class SegmentBins:
    """The segments' boxes (each grown by the radius) binned on a square XY grid of cells: the
    segments that may meet a box are those of the cells it overlaps (CSR: `start`, `ids`)."""

    def __init__(self, a: np.ndarray, b: np.ndarray, radius: float, cell: float = 4.0):
        self.lo = np.minimum(a, b) - radius
        self.hi = np.maximum(a, b) + radius
        self.cell = cell
        if not len(a):
            self.origin = np.zeros(2)
            self.nx = self.ny = 1
            self.start = np.zeros(2, np.int64)
            self.ids = np.zeros(0, np.int64)
            self.c0 = np.zeros((0, 2), np.int64)
            return
        self.origin = self.lo[:, :2].min(axis=0)
        c0 = np.floor((self.lo[:, :2] - self.origin) / cell).astype(np.int64)
        c1 = np.floor((self.hi[:, :2] - self.origin) / cell).astype(np.int64)
        self.nx, self.ny = int(c1[:, 0].max()) + 1, int(c1[:, 1].max()) + 1
        self.c0 = c0
        wx = c1[:, 0] - c0[:, 0] + 1
        count = wx * (c1[:, 1] - c0[:, 1] + 1)
        seg = np.repeat(np.arange(len(a)), count)
        j = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
        key = (c0[seg, 1] + j // wx[seg]) * self.nx + c0[seg, 0] + j % wx[seg]
        order = np.argsort(key, kind="stable")
        self.ids = seg[order]
        self.start = np.searchsorted(key[order], np.arange(self.nx * self.ny + 1))

    def pairs(self, box_lo: np.ndarray, box_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For boxes (q, 3) each: (query, segment) pairs, by query, of the segments whose grown
        box overlaps the query's box."""
        box_lo, box_hi = np.atleast_2d(box_lo), np.atleast_2d(box_hi)
        c0 = np.maximum(np.floor((box_lo[:, :2] - self.origin) / self.cell).astype(np.int64), 0)
        c1 = np.floor((box_hi[:, :2] - self.origin) / self.cell).astype(np.int64)
        c1 = np.minimum(c1, np.array([self.nx - 1, self.ny - 1]))
        wx = np.maximum(c1[:, 0] - c0[:, 0] + 1, 0)
        count = wx * np.maximum(c1[:, 1] - c0[:, 1] + 1, 0)
        q = np.repeat(np.arange(len(box_lo)), count)
        j = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
        wq = np.maximum(wx[q], 1)
        cell = (c0[q, 1] + j // wq) * self.nx + c0[q, 0] + j % wq
        first, length = self.start[cell], self.start[cell + 1] - self.start[cell]
        qq = np.repeat(q, length)
        at = np.arange(int(length.sum())) - np.repeat(np.cumsum(length) - length, length) + np.repeat(first, length)
        seg, cell = self.ids[at], np.repeat(cell, length)
        # a pair met in several cells is kept in one: the first cell both ranges share
        first_x = np.maximum(c0[qq, 0], self.c0[seg, 0])
        first_y = np.maximum(c0[qq, 1], self.c0[seg, 1])
        ok = cell == first_y * self.nx + first_x
        ok &= np.all(self.hi[seg] >= box_lo[qq], axis=1) & np.all(self.lo[seg] <= box_hi[qq], axis=1)
        return qq[ok], seg[ok]

    def near(self, box_lo: np.ndarray, box_hi: np.ndarray) -> np.ndarray:
        """Indices of the segments whose grown box overlaps the box [box_lo, box_hi]."""
        return np.sort(self.pairs(box_lo, box_hi)[1])


def _along(P: np.ndarray, n: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float, reach: float,
           bins: SegmentBins) -> np.ndarray:  # fmt: skip
    """e_s of every line within `reach`: the intervals of all (line, capsule) pairs near each
    other at once, then each line's own merged (_surface)."""
    ends = np.stack([P - reach * n, P + reach * n])
    q, seg = bins.pairs(ends.min(axis=0), ends.max(axis=0))
    o, u = P[q], n[q]
    parts = [_ball(o, u, a[seg], radius), _ball(o, u, b[seg], radius), _cylinder(o, u, a[seg], b[seg], radius)]
    lo = np.concatenate([x[0] for x in parts])
    hi = np.concatenate([x[1] for x in parts])
    return _merged(len(P), np.concatenate([q, q, q]), lo, hi, reach)


def _merged(lines: int, line: np.ndarray, lo: np.ndarray, hi: np.ndarray, reach: float) -> np.ndarray:
    """e_s of each of `lines` lines from the intervals [lo, hi] of the pairs (line (k,) its
    line), merged per line (_surface)."""
    keep = lo <= hi
    line, iv = line[keep], np.column_stack([lo[keep], hi[keep]])
    order = np.argsort(line, kind="stable")
    line, iv = line[order], iv[order]
    bounds = np.searchsorted(line, np.arange(lines + 1))
    return np.array([_surface(iv[bounds[k] : bounds[k + 1]], reach) for k in range(lines)])


def simulated_deviation(
    P: np.ndarray, n: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float, reach: float = REACH
) -> np.ndarray:
    """e_s (k,) for nominal points P (k, 3) with unit normals n, the toolpath's ball centres
    a → b (m, 3) per segment and the ball radius. Only the segments binned near each line's
    box are intersected (SegmentBins): the same ones the plain box test over all would keep."""
    P, n = np.asarray(P, np.float64).reshape(-1, 3), np.asarray(n, np.float64).reshape(-1, 3)
    out = np.full(len(P), np.inf)
    bins = SegmentBins(a, b, radius)
    todo = np.arange(len(P))
    # first within a short reach (a tenth of the segments): exact when |e_s| is below it,
    # since every capsule that meets the line that near has its box over the short box
    for r in (min(reach, SHORT_REACH), reach):
        if not len(todo):
            break
        e = _along(P[todo], n[todo], a, b, radius, r, bins)
        final = (np.abs(e) < r) | (r == reach)
        out[todo[final]] = e[final]
        todo = todo[~final]
    return out


SHORT_REACH = 0.5  # mm


def simulated_deviation_tools(
    P: np.ndarray, n: np.ndarray, a: np.ndarray, b: np.ndarray, tool_of: np.ndarray, tools: list,
    reach: float = REACH,
) -> np.ndarray:  # fmt: skip
    """e_s (k,) as simulated_deviation, for any cutter: tips a → b (m, 3) per segment, each cut
    by tools[tool_of[k]] (service.toolpath.cutters.Tool). What a move removes is the swept tool
    and its shank over it — the region on or above the swept tool's lower surface, the
    Z-buffer's model — and along each line that region is one interval per move, found by
    service.geometry.kernels.probe_lines.line_intervals (a ball's: its capsule, widened upwards by
    the shank over it; the two agree wherever the line does not pass over a capsule)."""
    from service.geometry.kernels.probe_lines import line_intervals

    P, n = np.asarray(P, np.float64).reshape(-1, 3), np.asarray(n, np.float64).reshape(-1, 3)
    rows = np.array([t.row() for t in tools])
    out = np.full(len(P), np.inf)
    if not len(a):
        return out
    bins = SegmentBins(a, b, max(t.rho_max for t in tools))
    bins.hi[:, 2] = np.inf  # the shank over the tool: a move removes all that stands above it
    todo = np.arange(len(P))
    for r in (min(reach, SHORT_REACH), reach):
        if not len(todo):
            break
        p, u = P[todo], n[todo]
        ends = np.stack([p - r * u, p + r * u])
        q, seg = bins.pairs(ends.min(axis=0), ends.max(axis=0))
        lo, hi = line_intervals(p, u, q, seg, a, b, np.asarray(tool_of, np.int64), rows, r)
        e = _merged(len(p), q, lo, hi, r)
        final = (np.abs(e) < r) | (r == reach)
        out[todo[final]] = e[final]
        todo = todo[~final]
    return out


def simulated_for(path, P: np.ndarray, n: np.ndarray, tool_radius: float, reach: float = REACH) -> np.ndarray:
    """e_s of a toolpath (service.toolpath.model.Toolpath) with its own cutters, or one ball of
    tool_radius: the capsules' closed form for one ball, simulated_deviation_tools else."""
    from service.check.run import segments_of, tip_segments, tools_of

    tools, tool_of_point = tools_of(path, tool_radius)
    if len(tools) == 1 and tools[0].shape == "ball":
        a, b, _, _ = segments_of(path, tools[0].R)
        return simulated_deviation(P, n, a, b, tools[0].R, reach)
    a, b, _, seg_end = tip_segments(path, tools, tool_of_point)
    return simulated_deviation_tools(P, n, a, b, tool_of_point[seg_end], tools, reach)


def simulated_deviation_reference(
    P: np.ndarray, n: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float, reach: float = REACH, samples: int = 4001
) -> np.ndarray:
    """The slow twin: membership (distance to a segment ≤ R) sampled along the line, the
    change of state found by bisection to 1e-12 mm."""

    def inside(x: np.ndarray) -> bool:
        ab = b - a
        L2 = np.maximum((ab * ab).sum(axis=1), 1e-300)
        t = np.clip(((x - a) * ab).sum(axis=1) / L2, 0.0, 1.0)
        d2 = ((a + t[:, None] * ab - x) ** 2).sum(axis=1)
        return bool((d2 <= radius * radius).any())

    return _sampled(P, n, inside, reach, samples)


def simulated_deviation_tools_reference(
    P: np.ndarray, n: np.ndarray, a: np.ndarray, b: np.ndarray, tool_of: np.ndarray, tools: list,
    reach: float = REACH, samples: int = 401,
) -> np.ndarray:  # fmt: skip
    """The slow twin of simulated_deviation_tools: membership — on or above the lower surface
    of some move's swept tool, that surface's height by tool_low_reference (a golden section
    on the tool model's profile, not the kernels' primitives) — sampled along the line, the
    change of state found by bisection."""
    from service.geometry.kernels.cutters import tool_low_reference

    def inside(x: np.ndarray) -> bool:
        return any(x[2] >= tool_low_reference(x[0], x[1], a[k], b[k], tools[tool_of[k]]) for k in range(len(a)))

    return _sampled(P, n, inside, reach, samples)


def _sampled(P: np.ndarray, n: np.ndarray, inside, reach: float, samples: int) -> np.ndarray:
    """e_s by a membership test `inside(x)` sampled along each line, each change of state
    found by bisection to 1e-12 mm (the twins above)."""

    def crossing(p: np.ndarray, u: np.ndarray, t0: float, t1: float) -> float:
        s0 = inside(p + t0 * u)
        for _ in range(80):
            mid = 0.5 * (t0 + t1)
            if inside(p + mid * u) == s0:
                t0 = mid
            else:
                t1 = mid
        return 0.5 * (t0 + t1)

    out = np.full(len(P), np.inf)
    ts = np.linspace(0.0, reach, samples)
    for k in range(len(P)):
        p, u = P[k], n[k]
        if not inside(p):
            for t0, t1 in zip(ts[:-1], ts[1:], strict=True):
                if inside(p + t1 * u):
                    out[k] = crossing(p, u, t0, t1)
                    break
        else:
            out[k] = -np.inf
            for t0, t1 in zip(ts[:-1], ts[1:], strict=True):
                if not inside(p - t1 * u):
                    out[k] = -crossing(p, -u, t0, t1)
                    break
    return out
