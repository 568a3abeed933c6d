"""The checking means (paper section 4.1): from a toolpath and a nominal solid, the machined
surface (Z-buffer of the ball's envelope), the signed deviation of every machined point from
the exact nominal faces, its status, and the data a report is made of.

Sign convention: e > 0 is **excess** (material left, the tool did not go deep enough), e < 0
is a **gouge** (material removed inside the nominal). The paper's "overcut"/"undercut" are
not used.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from service.check.params import TOLERANCES, CheckLimits, CheckParams, Tolerances
from service.errors import LimitError, ParameterError
from service.geometry.grid import grid_axes
from service.geometry.kernels.tools import assembly_collisions, block_max, zbuffer_tools
from service.geometry.kernels.zbuffer import zbuffer
from service.geometry.nominal import NominalPart, nominal_part
from service.toolpath.model import Toolpath
from service.toolpath.tools import Tool, ball

REACH_SHAPES = ("ball", "flat", "bull")  # the tools whose reach the drop-cutter knows
STATUSES = ("in_band", "excess", "gouge", "unreachable", "uncut", "not_checkable")
IN_BAND, EXCESS, GOUGE, UNREACHABLE, UNCUT, NOT_CHECKABLE = range(6)


@dataclass
class CheckResult:
    """Everything a report is made of; grid arrays are (ny, nx), point arrays (k,) for the
    k grid points whose vertical line meets the part."""

    params: CheckParams
    xs: np.ndarray
    ys: np.ndarray
    z_machined: np.ndarray  # (ny, nx)
    ij: np.ndarray  # (k, 2) row, column of each point
    z_nominal: np.ndarray  # (k,)
    e: np.ndarray  # (k,) NaN where not evaluated (uncut, not checkable)
    face: np.ndarray  # (k,) face of the nearest point (or of the nominal point when not evaluated)
    status: np.ndarray  # (k,) index into STATUSES
    line: np.ndarray  # (k,) source line of the segment that made the machined point, 0 if none
    rapid_cuts: list[dict]
    part: NominalPart
    timings: dict[str, float]
    counters: dict[str, float]
    toolpath_points: int
    toolpath_segments: int
    tools: list = field(default_factory=list)  # service.toolpath.tools.Tool each
    tool: np.ndarray | None = None  # (k,) index into tools of the segment that made the point, -1
    collisions: list = field(default_factory=list)  # the shank or holder in the part, per line


def peak_rss(reset: bool = False) -> int:
    """The process's peak resident memory since the last reset, bytes (Linux: VmHWM, reset
    through /proc/self/clear_refs); 0 where it cannot be read."""
    try:
        with open("/proc/self/status") as f:
            kb = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
        if reset:
            with open("/proc/self/clear_refs", "w") as f:
                f.write("5")
        return kb * 1024
    except (OSError, StopIteration, ValueError):
        return 0


def segments_of(path: Toolpath, tool_radius: float):
    """(a, b, rapid, end index) of the segments in ball centres; a single-point pass is a
    zero-length segment (the ball at rest)."""
    c = path.centers(tool_radius)
    ia, ib = segment_ends(path)
    return np.ascontiguousarray(c[ia]), np.ascontiguousarray(c[ib]), path.rapid[ib].copy(), ib


def segment_ends(path: Toolpath) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) point indices of every segment; a single-point pass is a zero-length one."""
    idx_a, idx_b = path.segments()
    starts = np.nonzero(path.breaks)[0]
    ends = np.append(starts[1:], len(path)) - 1
    lone = starts[starts == ends]
    return np.concatenate([idx_a, lone]), np.concatenate([idx_b, lone])


def tools_of(path: Toolpath, tool_radius: float) -> tuple[list[Tool], np.ndarray]:
    """The path's cutters and the index of each point's: the file's, else one ball of the
    check's radius."""
    if path.tools and path.tool is not None:
        return list(path.tools), path.tool
    return [ball(tool_radius)], np.zeros(len(path), np.int64)


def tip_segments(path: Toolpath, tools: list[Tool], tool_of_point: np.ndarray):
    """segments_of, in tool tips: a 'centre' CL point is its own tool's centre height above
    the tip."""
    pts = path.points
    if path.reference == "center":
        lift = np.array([t.centre_height for t in tools])[tool_of_point]
        pts = pts - np.column_stack([np.zeros(len(pts)), np.zeros(len(pts)), lift])
    ia, ib = segment_ends(path)
    return np.ascontiguousarray(pts[ia]), np.ascontiguousarray(pts[ib]), path.rapid[ib].copy(), ib


COLLISION_BLOCK = 16  # grid cells per side of the blocks whose highest point skips a segment


def assembly_check(path: Toolpath, tools: list[Tool], tool_of_point: np.ndarray, zn: np.ndarray, xs: np.ndarray,
                   ys: np.ndarray, g: float, tol: Tolerances) -> list[dict]:  # fmt: skip
    """The shank and the holder of every move (feed and rapid) against the part's highest
    point on each grid line of the check: per toolpath line, the deepest intrusion (mm), its
    place and the piece it hits; deepest first, at most 50."""
    a, b, _, seg_end = tip_segments(path, tools, tool_of_point)
    prims, start = [], [0]
    names: list[str] = []
    for tl in tools:
        for name, h, r_in, r_out, slope in tl.assembly():
            prims.append((h, r_in, r_out, slope))
            names.append(name)
        start.append(len(prims))
    height = np.where(np.isfinite(zn), zn, -np.inf)
    depth, jj, ii, pp = assembly_collisions(
        a, b, tool_of_point[seg_end], np.array(prims, float).reshape(-1, 4), np.array(start, np.int64), height,
        xs[0], ys[0], g, COLLISION_BLOCK, block_max(height, COLLISION_BLOCK),
    )  # fmt: skip
    hits = np.nonzero(depth > tol.rapid_cut)[0]
    by_line: dict[int, dict] = {}
    for k in hits:
        line = int(path.line[seg_end[k]])
        if line in by_line and by_line[line]["depth"] >= depth[k]:
            continue
        by_line[line] = {
            "line": line,
            "depth": float(depth[k]),
            "x": float(xs[ii[k]]),
            "y": float(ys[jj[k]]),
            "z": float(zn[jj[k], ii[k]]),
            "part": names[pp[k]],
            "tool": int(tool_of_point[seg_end[k]]),
            "rapid": bool(path.rapid[seg_end[k]]),
        }
    return sorted(by_line.values(), key=lambda c: -c["depth"])[:50]


def run_check(
    path: Toolpath,
    params: CheckParams,
    part: NominalPart | None = None,
    limits: CheckLimits = CheckLimits(),
    tol: Tolerances = TOLERANCES,
    progress=None,
    measure_memory: bool = False,
) -> CheckResult:
    """Simulate, project, classify. `progress(fraction, stage)` is called between stages."""
    timings: dict[str, float] = {}
    counters: dict[str, float] = {}

    def stage(name, t0):
        timings[name] = time.perf_counter() - t0
        if measure_memory:
            counters[f"peak_rss_bytes:{name}"] = float(peak_rss(reset=True))
        return time.perf_counter()

    if measure_memory:
        peak_rss(reset=True)
    t = time.perf_counter()
    report = progress or (lambda f, s: None)
    part = part or nominal_part(params.part)
    stage("nominal part", t)
    t = time.perf_counter()
    R = params.tool_radius
    xs, ys = grid_axes(part.box, params.grid_step, params.window)
    if len(xs) == 0 or len(ys) == 0:
        raise ParameterError("window", "the window holds no grid point of the part")
    if len(xs) * len(ys) > limits.max_grid_points:
        raise LimitError(
            "max_grid_points",
            f"the grid has {len(xs) * len(ys):,} points, over the limit of "
            f"{limits.max_grid_points:,}: use a larger grid_step",
        )
    tools, tool_of_point = tools_of(path, R)
    one_ball = len(tools) == 1 and tools[0].shape == "ball" and abs(tools[0].rho_max - R) <= 1e-12
    a, b, rapid, seg_end = segments_of(path, R) if one_ball else tip_segments(path, tools, tool_of_point)
    if len(a) > limits.max_segments:
        raise LimitError("max_segments", f"the toolpath has {len(a):,} segments, over {limits.max_segments:,}")
    report(0.05, "z-buffer")
    g = params.grid_step
    tool_of_seg = tool_of_point[seg_end]
    if one_ball:  # the ball kernel, on ball centres
        z_feed, z_rapid, s_feed, s_rapid, pairs = zbuffer(a, b, rapid, R, xs[0], ys[0], g, len(xs), len(ys))
    else:
        rows = np.array([t.row() for t in tools])
        z_feed, z_rapid, s_feed, s_rapid, pairs = zbuffer_tools(
            a, b, rapid, tool_of_seg, rows, xs[0], ys[0], g, len(xs), len(ys)
        )
    counters["zbuffer_pairs"] = float(pairs)
    t = stage("z-buffer", t)
    z_stock = part.box[5] + params.stock_allowance
    z_all = np.minimum(z_feed, z_rapid)
    seg = np.where(z_rapid < z_feed, s_rapid, s_feed)
    uncut_grid = ~(z_all < z_stock)
    z_m = np.minimum(z_all, z_stock)
    # rapids that remove material the feed moves did not: a collision on a real machine
    rc = z_rapid < np.minimum(z_feed, z_stock) - tol.rapid_cut
    rapid_cuts = []
    if rc.any():
        segs, counts = np.unique(s_rapid[rc], return_counts=True)
        for s_, c_ in sorted(zip(segs, counts, strict=True), key=lambda x: -x[1])[:50]:
            depth = float(np.max((np.minimum(z_feed, z_stock) - z_rapid)[rc & (s_rapid == s_)]))
            rapid_cuts.append({"line": int(path.line[seg_end[s_]]), "grid_points": int(c_), "depth": depth})
    report(0.35, "nominal heights")
    zn, fn, nn = part.nominal(xs, ys)
    nz = nn[..., 2]
    t = stage("nominal heights", t)
    collisions = []
    if any(tl.assembly() for tl in tools):
        report(0.45, "collisions")
        collisions = assembly_check(path, tools, tool_of_point, zn, xs, ys, g, tol)
        t = stage("collisions", t)
    hit = np.isfinite(zn)
    if params.features is not None:  # a part of the part, certified on purpose
        wanted = np.isin(part.face_features, params.features)
        hit &= np.append(wanted, False)[np.where(fn >= 0, fn, len(wanted))]
        if not hit.any():
            raise ParameterError("features", "no grid point of these features lies in the checked region")
    jj, ii = np.nonzero(hit)
    k = len(jj)
    status = np.full(k, IN_BAND, np.int8)
    uncut = uncut_grid[jj, ii]
    not_checkable = (np.abs(nz[jj, ii]) < tol.not_checkable_nz) & ~uncut
    status[uncut] = UNCUT
    status[not_checkable] = NOT_CHECKABLE
    ev = status == IN_BAND
    e = np.full(k, np.nan)
    face = fn[jj, ii].copy()
    report(0.5, "projection")
    pts = np.column_stack([xs[ii[ev]], ys[jj[ev]], z_m[jj[ev], ii[ev]]])
    proj = part.projector.project(pts)
    counters["projected_points"] = float(len(pts))
    counters["projected_by_occ"] = float(proj.exact_by_occ.sum())
    t = stage("projection", t)
    e[ev] = proj.e
    face[ev] = proj.face
    band = params.band
    st = np.full(len(pts), IN_BAND, np.int8)
    st[proj.e > band.upper] = EXCESS
    st[proj.e < band.lower] = GOUGE
    report(0.8, "reachability")
    # reachability of each excess, in 3 axes: a ball touching a nominal point Q, centred at
    # C = Q + R n, must stay out of the solid and get there from above (a ball dropped over
    # C comes down to C). Two points are asked: N, the nominal point of the vertical line (a
    # ball there would have taken the column above N down to N: where none can — a wall's
    # foot, a groove tighter than R — the excess is the part's), and P, the machined point's
    # nearest point (the ball under an overhang leaves air, not material, below it). Where
    # either cannot be reached, the excess is the part's and the tool's, not the toolpath's.
    exc = np.nonzero(st == EXCESS)[0]
    if len(exc):
        kk = np.nonzero(ev)[0][exc]
        N = np.column_stack([xs[ii[kk]], ys[jj[kk]], zn[jj[kk], ii[kk]]])
        # one drop-cutter answers both questions: a ball dropped over C stops at C exactly
        # when it is free there and free above; in the solid, or under an overhang, it stops
        # higher (its first contact from above is at or over C). P is asked only where N
        # is reachable.
        # the tool of the segment that machined each point, placed touching the point with
        # its own surface's normal (a ball: centred at Q + R n; a flat or bull-nose end:
        # its corner ball there, on the corner circle), then dropped (service.geometry.
        # tool_drop). A tapered tool's or a drill's reach is not known yet: its excess
        # stays the toolpath's (a verdict is never better than the evidence)
        seg_exc = seg[jj[kk], ii[kk]]
        t_exc = np.where(seg_exc >= 0, tool_of_seg[np.maximum(seg_exc, 0)], -1)
        reach = np.ones(len(exc), bool)
        for t_index, tool in enumerate(tools):
            mine = np.nonzero(t_exc == t_index)[0]
            if tool.shape not in REACH_SHAPES or not len(mine):
                continue
            dropper = part.tool_dropper(tool)
            at_n = dropper.touching(N[mine], nn[jj[kk[mine]], ii[kk[mine]]])
            ok = ~dropper.blocked(at_n, tol.reach_slack)
            if ok.any():
                sel = exc[mine[ok]]
                ok[ok] = ~dropper.blocked(dropper.touching(proj.P[sel], proj.n[sel]), tol.reach_slack)
            reach[mine] = ok
        st[exc[~reach]] = UNREACHABLE
    counters["reachability_checks"] = float(len(exc))
    t = stage("reachability", t)
    status[ev] = st
    seg_k = seg[jj, ii]
    line = np.where(seg_k >= 0, path.line[seg_end[np.maximum(seg_k, 0)]], 0)
    tool_k = np.where(seg_k >= 0, tool_of_seg[np.maximum(seg_k, 0)], -1)
    ij = np.column_stack([jj, ii])
    report(1.0, "done")
    return CheckResult(
        params,
        xs,
        ys,
        z_m,
        ij,
        zn[jj, ii],
        e,
        face,
        status,
        line,
        rapid_cuts,
        part,
        timings,
        counters,
        len(path),
        len(a),
        tools,
        tool_k,
        collisions,
    )
