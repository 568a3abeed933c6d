"""The checking means (paper section 4.1): from a toolpath and a nominal solid, the machined
surface (Z-buffer of the ball's envelope), the signed deviation of every machined point from
the exact nominal faces, its status, and the data a report is made of.

Sign convention: e > 0 is **excess** (material left, the tool did not go deep enough), e < 0
is a **gouge** (material removed inside the nominal). The paper's "overcut"/"undercut" are
not used.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, TypedDict, Unpack

import numpy as np
from numba import parallel_chunksize

from service.check.engines import Engine, LocalTiles
from service.check.params import TILE_POINTS, TOLERANCES, CheckLimits, CheckParams, Tolerances
from service.check.statuses import EXCESS, GOUGE, IN_BAND, NOT_CHECKABLE, UNCUT, UNREACHABLE
from service.errors import LimitError, ParameterError
from service.geometry.grid import grid_axes
from service.geometry.kernels.assembly import assembly_collisions, block_max
from service.geometry.kernels.zbuffer import machined_surface, zbuffer, zbuffer_tools
from service.geometry.nominal import NominalPart, nominal_part
from service.geometry.nominal_cache import NominalCache
from service.toolpath.cutters import Tool, ball
from service.toolpath.model import Toolpath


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
    tools: list = field(default_factory=list)  # service.toolpath.cutters.Tool each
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


def tip_points(path: Toolpath, tools: list[Tool], tool_of_point: np.ndarray) -> np.ndarray:
    """The CL points as tool tips: a 'centre' CL point is its own tool's centre height above
    the tip."""
    pts = path.points
    if path.reference == "center":
        lift = np.array([t.centre_height for t in tools])[tool_of_point]
        pts = pts - np.column_stack([np.zeros(len(pts)), np.zeros(len(pts)), lift])
    return pts


def tip_segments(path: Toolpath, tools: list[Tool], tool_of_point: np.ndarray):
    """segments_of, in tool tips (tip_points)."""
    pts = tip_points(path, tools, tool_of_point)
    ia, ib = segment_ends(path)
    return np.ascontiguousarray(pts[ia]), np.ascontiguousarray(pts[ib]), path.rapid[ib].copy(), ib


COLLISION_BLOCK = 16  # grid cells per side of the blocks whose highest point skips a segment
MAX_COLLISIONS = 50


@dataclass(frozen=True)
class Assembly:
    """The shanks and holders of a check's tools, and every move in tool tips: what a tile
    needs to find where they enter the part (service.geometry.kernels.assembly.assembly_collisions)."""

    a: np.ndarray  # (m, 3) tip at each segment's start, mm
    b: np.ndarray  # (m, 3) at its end
    tool_of_seg: np.ndarray  # (m,)
    prims: np.ndarray  # (p, 4) h, r_in, r_out, slope of every tool's pieces
    prim_start: np.ndarray  # (tools + 1,) tool t's pieces from prim_start[t]
    names: tuple[str, ...]  # each piece's name (shank, holder...)
    reach: np.ndarray  # (m,) how far from its XY segment a segment's pieces reach


def assembly_of(path: Toolpath, tools: list[Tool], tool_of_point: np.ndarray) -> Assembly | None:
    """The assembly of the check's tools over every move (feed and rapid); None when no tool
    has more than its flutes."""
    if not any(tl.assembly() for tl in tools):
        return None
    a, b, _, seg_end = tip_segments(path, tools, tool_of_point)
    prims, start, names = [], [0], []
    for tl in tools:
        for name, h, r_in, r_out, slope in tl.assembly():
            prims.append((h, r_in, r_out, slope))
            names.append(name)
        start.append(len(prims))
    prim = np.array(prims, float).reshape(-1, 4)
    start_ = np.array(start, np.int64)
    tool_of_seg = tool_of_point[seg_end]
    reach_of_tool = np.array([prim[start_[t] : start_[t + 1], 2].max(initial=0.0) for t in range(len(tools))])
    return Assembly(a, b, tool_of_seg, prim, start_, tuple(names), reach_of_tool[tool_of_seg])


def collisions_of(hits: dict[int, tuple], path: Toolpath, seg_end: np.ndarray, tools_of_seg: np.ndarray,
                  names: tuple[str, ...], xs: np.ndarray, ys: np.ndarray, tol: Tolerances) -> list[dict]:  # fmt: skip
    """Per toolpath line, the deepest intrusion (mm) of the part into a shank or holder over
    the segments' deepest (`hits`: segment → depth, row, column, piece, height), its place and
    the piece it hits; deepest first, at most MAX_COLLISIONS."""
    by_line: dict[int, dict] = {}
    for k in sorted(hits):
        depth, j, i, p, z = hits[k]
        if depth <= tol.rapid_cut:
            continue
        line = int(path.line[seg_end[k]])
        if line in by_line and by_line[line]["depth"] >= depth:
            continue
        by_line[line] = {
            "line": line,
            "depth": float(depth),
            "x": float(xs[i]),
            "y": float(ys[j]),
            "z": float(z),
            "part": names[p],
            "tool": int(tools_of_seg[k]),
            "rapid": bool(path.rapid[seg_end[k]]),
        }
    return sorted(by_line.values(), key=lambda c: -c["depth"])[:MAX_COLLISIONS]


# each stage of a tile: its share of the tile's time (for progress) and the stage after it
STAGES = {"z-buffer": 0.3, "nominal heights": 0.15, "projection": 0.3, "reachability": 0.25}


def tile_ranges(ny: int, nx: int, tile_points: int, rows_multiple: int = 1) -> list[tuple[int, int, int, int]]:
    """(j0, j1, i0, i1) of the tiles covering ny × nx: strips of whole rows, of at most
    `tile_points` points (at least one row), their heights a multiple of `rows_multiple` (the
    maps' blocks then never straddle two tiles). Whole rows keep the points of tile after tile
    in the grid's row order: a report is written as its tiles come."""
    rows = max(1, tile_points // max(1, nx))
    rows = max(rows_multiple, rows - rows % rows_multiple)
    return [(j0, min(j0 + rows, ny), 0, nx) for j0 in range(0, ny, rows)]


@dataclass
class Setup:
    """What every tile of a check shares: the grid, the tools, the segments and their reach."""

    xs: np.ndarray
    ys: np.ndarray
    g: float
    tools: list[Tool]
    tool_of_point: np.ndarray
    one_ball: bool
    a: np.ndarray
    b: np.ndarray
    rapid: np.ndarray
    seg_end: np.ndarray
    tool_of_seg: np.ndarray
    rows: np.ndarray | None  # the tools' kernel rows (not for the one ball)
    reach: np.ndarray  # (m,) how far from its XY segment a segment's tool reaches
    R: float  # the ball's radius (the check's tool radius)
    z_stock: float
    wanted: np.ndarray | None  # faces of the features asked (None: all)
    assembly: Assembly | None  # the shanks and holders, when a tool has them


@dataclass
class Tile:
    """A tile's share of a check: its grids, its points (global row, column) and their values,
    the rapids through material it saw per segment (count, depth)."""

    j0: int
    i0: int
    z_m: np.ndarray
    jj: np.ndarray
    ii: np.ndarray
    z_nominal: np.ndarray
    e: np.ndarray
    face: np.ndarray
    status: np.ndarray
    line: np.ndarray
    tool: np.ndarray
    rapid_cuts: dict[int, tuple[int, float]]
    hits: dict[int, tuple]  # segment → its shank's or holder's deepest in the part here


@dataclass(frozen=True)
class TileInput:
    """All a tile needs, and nothing of the rest: its box in the grid, the grid's origin and
    step, its own axes, the segments that reach it (their numbers in the toolpath, their lines)
    and the tools — plain arrays, to compute anywhere (service.check.engines)."""

    box: tuple[int, int, int, int]
    x0: float
    y0: float
    g: float
    xs: np.ndarray
    ys: np.ndarray
    one_ball: bool
    R: float
    a: np.ndarray
    b: np.ndarray
    rapid: np.ndarray
    tool_of_seg: np.ndarray
    rows: np.ndarray | None
    tools: list[Tool]
    seg: np.ndarray  # the toolpath's number of each segment here
    lines: np.ndarray  # the source line of each
    z_stock: float
    wanted: np.ndarray | None
    # the moves whose shank or holder reaches the tile (their numbers, tips, tools), and the
    # pieces (Assembly); None without an assembly
    c_seg: np.ndarray | None = None
    c_a: np.ndarray | None = None
    c_b: np.ndarray | None = None
    c_tool: np.ndarray | None = None
    prims: np.ndarray | None = None
    prim_start: np.ndarray | None = None


def _meets(a: np.ndarray, b: np.ndarray, reach: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray:
    """The segments a → b (m, 3) whose XY box grown by reach (m,) meets box (x0, x1, y0, y1)."""
    lo = np.minimum(a[:, :2], b[:, :2]) - reach[:, None]
    hi = np.maximum(a[:, :2], b[:, :2]) + reach[:, None]
    x0, x1, y0, y1 = box
    return np.nonzero((hi[:, 0] >= x0) & (lo[:, 0] <= x1) & (hi[:, 1] >= y0) & (lo[:, 1] <= y1))[0]


def tile_input(s: Setup, path: Toolpath, box: tuple[int, int, int, int]) -> TileInput:
    """The tile's input: the segments whose reach meets it (a grid step of margin: the kernel
    clips exactly), in the toolpath's order (the lowest number wins a tie, as untiled)."""
    j0, j1, i0, i1 = box
    around = (s.xs[i0] - s.g, s.xs[i1 - 1] + s.g, s.ys[j0] - s.g, s.ys[j1 - 1] + s.g)
    idx = _meets(s.a, s.b, s.reach, around)
    inp = TileInput(
        box, float(s.xs[0]), float(s.ys[0]), s.g, s.xs[i0:i1], s.ys[j0:j1], s.one_ball, s.R, s.a[idx], s.b[idx],
        s.rapid[idx], s.tool_of_seg[idx], s.rows, s.tools, idx, path.line[s.seg_end[idx]], s.z_stock, s.wanted,
    )  # fmt: skip
    if s.assembly is None:
        return inp
    asm = s.assembly
    c = _meets(asm.a, asm.b, asm.reach, around)
    return replace(
        inp, c_seg=c, c_a=asm.a[c], c_b=asm.b[c], c_tool=asm.tool_of_seg[c], prims=asm.prims,
        prim_start=asm.prim_start,
    )  # fmt: skip


def check_tile(
    s: TileInput, params: CheckParams, part: NominalPart, tol: Tolerances, clock, counters: dict[str, float],
    cache: NominalCache | None = None,
) -> Tile:  # fmt: skip
    """One tile, stage by stage (`clock(stage)` after each): the Z-buffer of the segments that
    reach it, the nominal heights, the projection of its machined points, the reach of their
    excess. Every value is the one the untiled check computes (the grid's own coordinates)."""
    j0, _, i0, _ = s.box
    xs, ys, g = s.xs, s.ys, s.g
    nx, ny = len(xs), len(ys)
    a, b, rapid = s.a, s.b, s.rapid
    # the bands of rows handed to the threads four at a time, as they finish: the part's
    # features crowd some rows, and a half of the grid each left one core idle
    with parallel_chunksize(4):
        if s.one_ball:  # the ball kernel, on ball centres
            z_feed, z_rapid, s_feed, s_rapid, pairs = zbuffer(a, b, rapid, s.R, s.x0, s.y0, g, nx, ny, 8, i0, j0)
        else:
            z_feed, z_rapid, s_feed, s_rapid, pairs = zbuffer_tools(
                a, b, rapid, s.tool_of_seg, s.rows, s.x0, s.y0, g, nx, ny, 8, i0, j0
            )
    counters["zbuffer_pairs"] += float(pairs)
    z_stock = s.z_stock
    # rapids that remove material the feed moves did not (rc): a collision on a real machine
    z_m, seg, uncut_grid, rc = machined_surface(z_feed, z_rapid, s_feed, s_rapid, z_stock, tol.rapid_cut)
    cuts: dict[int, tuple[int, float]] = {}
    if rc.any():
        below = np.minimum(z_feed, z_stock) - z_rapid
        for s_, c_ in zip(*np.unique(s_rapid[rc], return_counts=True), strict=True):
            cuts[int(s.seg[s_])] = (int(c_), float(np.max(below[rc & (s_rapid == s_)])))
    clock("z-buffer")
    zn, fn, nn = part.nominal(xs, ys, cache)
    clock("nominal heights")
    hits = _assembly_hits(s, zn)
    if s.c_seg is not None:
        clock("collisions")
    hit = np.isfinite(zn)
    if s.wanted is not None:  # a part of the part, certified on purpose
        hit &= np.append(s.wanted, False)[np.where(fn >= 0, fn, len(s.wanted))]
    # the points by their flat index in the tile (row order, as np.nonzero): a gather from
    # a flat array costs a third of a two-index one, and there are a dozen per tile
    flat = np.flatnonzero(hit)
    jj, ii = np.divmod(flat, nx)
    k = len(jj)
    status = np.full(k, IN_BAND, np.int8)
    uncut = uncut_grid.ravel()[flat]
    not_checkable = (np.abs(nn.reshape(-1, 3)[flat, 2]) < tol.not_checkable_nz) & ~uncut
    status[uncut] = UNCUT
    status[not_checkable] = NOT_CHECKABLE
    ev = status == IN_BAND
    e = np.full(k, np.nan)
    face = fn.ravel()[flat]
    pts = np.column_stack([xs[ii[ev]], ys[jj[ev]], z_m.ravel()[flat[ev]]])
    proj = part.projector.project(pts)
    counters["projected_points"] += float(len(pts))
    counters["projected_by_occ"] += float(proj.exact_by_occ.sum())
    clock("projection")
    e[ev] = proj.e
    face[ev] = proj.face
    band = params.band
    st = np.full(len(pts), IN_BAND, np.int8)
    st[proj.e > band.upper] = EXCESS
    st[proj.e < band.lower] = GOUGE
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
        # tool_drop, cone_drop). A tool the part has no drop-cutter for (a face it cannot
        # solve: NominalPart.reach_known) leaves its excess the toolpath's (a verdict is
        # never better than the evidence)
        seg_exc = seg[jj[kk], ii[kk]]
        t_exc = _of_segment(s.tool_of_seg, seg_exc, -1)
        reach = np.ones(len(exc), bool)
        for t_index, tool in enumerate(s.tools):
            mine = np.nonzero(t_exc == t_index)[0]
            if not len(mine) or not part.reach_known(tool):
                continue
            dropper = part.tool_dropper(tool)
            at = (jj[kk[mine]], ii[kk[mine]])
            ok = part.reaches_nominal(tool, xs, ys, *at, N[mine], nn[at], tol.reach_slack, cache)
            if ok.any():
                sel = exc[mine[ok]]
                ok[ok] = ~dropper.blocked(dropper.touching(proj.P[sel], proj.n[sel]), tol.reach_slack)
            reach[mine] = ok
        st[exc[~reach]] = UNREACHABLE
    counters["reachability_checks"] += float(len(exc))
    clock("reachability")
    status[ev] = st
    seg_k = seg.ravel()[flat]
    line = _of_segment(s.lines, seg_k, 0)
    tool_k = _of_segment(s.tool_of_seg, seg_k, -1)
    return Tile(j0, i0, z_m, jj + j0, ii + i0, zn.ravel()[flat], e, face, status, line, tool_k, cuts, hits)


def _assembly_hits(s: TileInput, zn: np.ndarray) -> dict[int, tuple]:
    """Per segment whose shank or holder enters the part on this tile, its deepest there:
    (depth, grid row, grid column, piece, the part's height there)."""
    if s.c_seg is None or s.prims is None or s.prim_start is None or not len(s.c_seg):
        return {}
    j0, _, i0, _ = s.box
    height = np.where(np.isfinite(zn), zn, -np.inf)
    depth, at_j, at_i, at_p = assembly_collisions(
        s.c_a, s.c_b, s.c_tool, s.prims, s.prim_start, height, s.x0, s.y0, s.g, COLLISION_BLOCK,
        block_max(height, COLLISION_BLOCK), i0, j0,
    )  # fmt: skip
    return {
        int(s.c_seg[k]): (
            float(depth[k]),
            int(at_j[k]) + j0,
            int(at_i[k]) + i0,
            int(at_p[k]),
            float(zn[at_j[k], at_i[k]]),
        )
        for k in np.nonzero(depth > 0)[0]
    }


class _Clock:
    """Each stage's time summed over the tiles (`clock(stage)` as one ends, `add` for a tile
    timed elsewhere), its peak memory when asked, and the progress of a tile's stages."""

    def __init__(self, report, measure_memory: bool, timings: dict[str, float], counters: dict[str, float]):
        self.report, self.measure_memory = report, measure_memory
        self.timings, self.counters = timings, counters
        self.tile, self.tiles = 0, 1  # the tile being computed (its index), of how many
        self.last = time.perf_counter()

    def add(self, name: str, seconds: float) -> None:
        self.timings[name] = self.timings.get(name, 0.0) + seconds

    def __call__(self, name: str) -> None:
        self.add(name, time.perf_counter() - self.last)
        if self.measure_memory:
            key = f"peak_rss_bytes:{name}"
            self.counters[key] = max(self.counters.get(key, 0.0), float(peak_rss(reset=True)))
        if name in STAGES:  # progress: the stages done of this tile, and the next one
            names = list(STAGES)
            done = sum(STAGES[n] for n in names[: names.index(name) + 1])
            following = names[(names.index(name) + 1) % len(names)]
            if following != names[0]:
                tile = f"tile {self.tile + 1} of {self.tiles}: " if self.tiles > 1 else ""
                self.report(0.05 + 0.85 * (self.tile + done) / self.tiles, tile + following)
        self.last = time.perf_counter()


def _of_segment(values: np.ndarray, seg: np.ndarray, missing: int) -> np.ndarray:
    """values[seg], `missing` where seg is -1 (no segment made the point; a tile may have none)."""
    if not len(values):
        return np.full(len(seg), missing, values.dtype)
    out = values[seg]  # -1 reads the last value, replaced below
    out[seg < 0] = missing
    return out


class _Events:
    """What the tiles say of whole moves: the rapids through material per segment (grid points,
    deepest), the deepest intrusion of each segment's shank or holder."""

    def __init__(self) -> None:
        self.cuts: dict[int, list] = {}
        self.hits: dict[int, tuple] = {}

    def add(self, t: Tile) -> None:
        for seg, (count, depth) in t.rapid_cuts.items():
            c = self.cuts.setdefault(seg, [0, 0.0])
            c[0] += count
            c[1] = max(c[1], depth)
        for seg, hit in t.hits.items():
            # the deepest; of equal depths the lower piece, then the lower row: the one the
            # kernel finds first on the whole grid (pieces, then rows in order)
            old = self.hits.get(seg)
            if old is None or hit[0] > old[0] or (hit[0] == old[0] and hit[3] < old[3]):
                self.hits[seg] = hit

    def rapid_cuts(self, path: Toolpath, seg_end: np.ndarray) -> list[dict]:
        return [
            {"line": int(path.line[seg_end[seg]]), "grid_points": c[0], "depth": c[1]}
            for seg, c in sorted(sorted(self.cuts.items()), key=lambda kv: -kv[1][0])[:50]
        ]

    def collisions(self, path: Toolpath, s: Setup, tol: Tolerances) -> list[dict]:
        if s.assembly is None:
            return []
        return collisions_of(self.hits, path, s.seg_end, s.tool_of_seg, s.assembly.names, s.xs, s.ys, tol)


class Sink(Protocol):
    """Where a check's tiles go, one after the other in the grid's row order."""

    rows_multiple: int  # the tiles' heights are a multiple of it

    def take(self, tile: Tile) -> None: ...


class Merge:
    """A sink that is a task of its own (a report's files, service.check.stream): called with
    the tiles in the grid's row order wherever the engine runs it — here, or on a Dask worker,
    so it pickles and writes to the shared folder — it returns what the tiles said of whole
    moves and what `merge` makes of them."""

    rows_multiple = 1  # the tiles' heights are a multiple of it

    def __call__(self, tiles: Iterator[Tile]) -> tuple[_Events, Any]:
        events = _Events()

        def seen() -> Iterator[Tile]:
            for tile in tiles:
                events.add(tile)
                yield tile

        return events, self.merge(seen())

    def merge(self, tiles: Iterator[Tile]) -> Any:
        raise NotImplementedError


@dataclass
class TileRun:
    """A check whose tiles went to a sink: its setup, what the tiles said of whole moves, each
    stage's time and counters, and what a Merge made of the tiles."""

    setup: Setup
    events: _Events
    timings: dict[str, float]
    counters: dict[str, float]
    merged: Any = None


class RunOptions(TypedDict, total=False):
    """How a check runs, beside what it checks: the keywords that run_tiles, run_check and
    service.check.stream.stream_check take (each missing one: the default of run_tiles)."""

    limits: CheckLimits  # the grid's and the toolpath's bounds (default CheckLimits())
    tol: Tolerances  # default TOLERANCES
    progress: Callable[[float, str], None] | None  # progress(fraction, stage) between stages
    measure_memory: bool  # each stage's peak RSS into the counters
    tile_points: int  # grid points of a tile (default TILE_POINTS)
    cache: NominalCache | None  # the nominal heights, where it has them
    engine: Engine | None  # where the tiles are computed (default: here, LocalTiles)


def run_tiles(
    path: Toolpath,
    params: CheckParams,
    sink_for: Callable[[Setup], Sink | Merge],
    part: NominalPart | None = None,
    **how: Unpack[RunOptions],
) -> tuple[TileRun, NominalPart]:
    """Simulate, project, classify, tile by tile on `engine` (service.check.engines: here, or a
    Dask cluster), each tile handed to the sink made for the check, in the grid's row order;
    the nominal heights from `cache` where it has them (RunOptions)."""
    limits = how.get("limits", CheckLimits())
    tol = how.get("tol", TOLERANCES)
    progress = how.get("progress")
    measure_memory = how.get("measure_memory", False)
    cache = how.get("cache")
    timings: dict[str, float] = {}
    counters: dict[str, float] = dict.fromkeys(
        ("zbuffer_pairs", "projected_points", "projected_by_occ", "reachability_checks"), 0.0
    )
    report = progress or (lambda f, s: None)
    clock = _Clock(report, measure_memory, timings, counters)

    if measure_memory:
        peak_rss(reset=True)
    part = part or nominal_part(params.part)
    clock("nominal part")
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
    tool_of_seg = tool_of_point[seg_end]
    rows = None if one_ball else np.array([t.row() for t in tools])
    reach = np.full(len(a), R) if rows is None else np.array([t.rho_max for t in tools])[tool_of_seg]
    wanted = None if params.features is None else np.isin(part.face_features, params.features)
    setup = Setup(
        xs, ys, params.grid_step, tools, tool_of_point, one_ball, a, b, rapid, seg_end, tool_of_seg, rows, reach, R,
        part.box[5] + params.stock_allowance, wanted, assembly_of(path, tools, tool_of_point),
    )  # fmt: skip
    sink = sink_for(setup)
    boxes = tile_ranges(len(ys), len(xs), how.get("tile_points", TILE_POINTS), sink.rows_multiple)
    clock.tiles = len(boxes)
    report(0.05, "z-buffer" if len(boxes) == 1 else f"tile 1 of {len(boxes)}: z-buffer")

    def on_done(done: int) -> None:
        clock.tile = done
        if done < len(boxes):
            report(0.05 + 0.85 * done / len(boxes), f"tile {done + 1} of {len(boxes)}")

    inputs = [tile_input(setup, path, box) for box in boxes]
    engine = how.get("engine") or LocalTiles()
    if isinstance(sink, Merge):
        events, merged = engine.merge(inputs, params, part, tol, cache, clock, counters, on_done, sink)
        return TileRun(setup, events, timings, counters, merged), part
    events = _Events()

    def take(tile: Tile) -> None:
        events.add(tile)
        sink.take(tile)

    engine.run(inputs, params, part, tol, cache, clock, counters, on_done, take)
    return TileRun(setup, events, timings, counters), part


class _Collect:
    """The tiles kept, to be merged into one CheckResult."""

    rows_multiple = 1

    def __init__(self) -> None:
        self.tiles: list[Tile] = []

    def take(self, tile: Tile) -> None:
        self.tiles.append(tile)


def run_check(
    path: Toolpath, params: CheckParams, part: NominalPart | None = None, **how: Unpack[RunOptions]
) -> CheckResult:
    """The check (run_tiles) with every array in memory: its tiles merged into the result an
    untiled check gives, bit for bit. A report of any grid is written as its tiles come by
    service.check.stream instead."""
    sink = _Collect()
    run, part = run_tiles(path, params, lambda _: sink, part, **how)
    report = how.get("progress") or (lambda f, s: None)
    report(0.9, "merging")
    res = _merge(run, sink.tiles, path, params, part, how.get("tol", TOLERANCES))
    report(1.0, "done")
    return res


def no_points() -> ParameterError:
    """A check of features none of whose points lies in the checked region."""
    return ParameterError("features", "no grid point of these features lies in the checked region")


def _merge(run: TileRun, tiles: list[Tile], path: Toolpath, params: CheckParams, part: NominalPart,
           tol: Tolerances) -> CheckResult:  # fmt: skip
    """The tiles as one check: grids put together, points tile after tile (whole rows: the
    grid's row order)."""
    s = run.setup
    ny, nx = len(s.ys), len(s.xs)
    z_m = np.empty((ny, nx))
    for t in tiles:
        h, w = t.z_m.shape
        z_m[t.j0 : t.j0 + h, t.i0 : t.i0 + w] = t.z_m

    def points(name: str) -> np.ndarray:
        return np.concatenate([getattr(t, name) for t in tiles])

    jj, ii = points("jj"), points("ii")
    if s.wanted is not None and not len(jj):
        raise no_points()
    return CheckResult(
        params, s.xs, s.ys, z_m, np.column_stack([jj, ii]), points("z_nominal"), points("e"), points("face"),
        points("status"), points("line"), run.events.rapid_cuts(path, s.seg_end), part, run.timings, run.counters,
        len(path), len(s.a), s.tools, points("tool"), run.events.collisions(path, s, tol),
    )  # fmt: skip
