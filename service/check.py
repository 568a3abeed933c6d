"""The checking means (paper section 4.1): from a toolpath and a nominal solid, the machined
surface (Z-buffer of the ball's envelope), the signed deviation of every machined point from
the exact nominal faces, its status, and the data a report is made of.

Sign convention: e > 0 is **excess** (material left, the tool did not go deep enough), e < 0
is a **gouge** (material removed inside the nominal). The paper's "overcut"/"undercut" are
not used.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from cad.testpart import TestPart, TestPartParams, build_testpart
from service.dropcutter import DropCutter
from service.errors import GeometryError, LimitError, ParameterError
from service.kernels.nominal import nominal_heights
from service.kernels.zbuffer import zbuffer
from service.projection import Projector
from service.toolpath import Toolpath

STATUSES = ("in_band", "excess", "gouge", "unreachable", "uncut", "not_checkable")
IN_BAND, EXCESS, GOUGE, UNREACHABLE, UNCUT, NOT_CHECKABLE = range(6)


@dataclass(frozen=True)
class Tolerances:
    """Numerical tolerances of the checking means, each with its reason."""

    # a nominal face is "vertical" for a vertical line below this |n_z| (0.57 deg from
    # vertical): the line meets it at a grazing angle and e is not a check of that face
    not_checkable_nz: float = 0.01
    # reachability: the ball at C = P + R n cannot be there in 3 axes when a ball dropped
    # over C stops more than this above it (it is in the solid, or under an overhang); the
    # slack absorbs the round-off of P, n and the drop (~1e-9)
    reach_slack: float = 1e-7
    # a rapid "removes material" where it goes this much below what the feed moves leave
    rapid_cut: float = 1e-6
    # sampling step (mm) for bracketing the roots of vertical lines on curved faces
    root_step: float = 0.1


TOLERANCES = Tolerances()


@dataclass(frozen=True)
class Band:
    """The tolerance band [lower, upper] on e, mm, and how it was given."""

    lower: float
    upper: float
    source: str  # "cam" (Mt, hc), "explicit", "iso"

    @classmethod
    def from_params(cls, chordal=None, scallop=None, lower=None, upper=None, iso_t=None) -> "Band":
        styles = [chordal is not None or scallop is not None, lower is not None or upper is not None, iso_t is not None]
        if sum(styles) > 1:
            raise ParameterError("band", "give the band as chordal/scallop, or lower/upper, or iso_t — one of them")
        for name, v in (("chordal", chordal), ("scallop", scallop), ("lower", lower), ("upper", upper), ("iso_t", iso_t)):
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ParameterError(name, f"must be a finite number of mm, got {v!r}")
        if styles[1]:
            if lower is None or upper is None:
                raise ParameterError("lower" if lower is None else "upper", "lower and upper go together")
            if not lower < upper:
                raise ParameterError("lower", f"lower ({lower}) must be below upper ({upper})")
            if lower > 0 or upper < 0:
                raise ParameterError("lower", "the band must contain 0 (the nominal surface)")
            return cls(float(lower), float(upper), "explicit")
        if styles[2]:
            if not iso_t > 0:
                raise ParameterError("iso_t", f"must be > 0 mm, got {iso_t}")
            # ISO 1101 profile tolerance: a zone of total width t centred on the nominal
            return cls(-iso_t / 2, iso_t / 2, "iso")
        mt = 0.01 if chordal is None else chordal
        hc = 0.01 if scallop is None else scallop
        if mt < 0:
            raise ParameterError("chordal", f"must be >= 0 mm, got {mt}")
        if hc < 0:
            raise ParameterError("scallop", f"must be >= 0 mm, got {hc}")
        if mt == 0 and hc == 0:
            raise ParameterError("chordal", "chordal and scallop cannot both be 0: the band would be empty")
        # Tournier 1996: respecting Mt and hc keeps the surface within [-Mt, Mt + hc]
        return cls(-float(mt), float(mt + hc), "cam")


@dataclass(frozen=True)
class CheckLimits:
    max_grid_points: int = 25_000_000
    max_segments: int = 10_000_000


@dataclass(frozen=True)
class CheckParams:
    tool_radius: float
    grid_step: float = 0.5
    band: Band = field(default_factory=Band.from_params)
    stock_allowance: float = 1.0  # stock top above the part's highest point, mm
    part: TestPartParams = field(default_factory=TestPartParams)
    window: tuple[float, float, float, float] | None = None  # x0, y0, x1, y1 of the grid, mm

    def __post_init__(self) -> None:
        r = self.tool_radius
        if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
            raise ParameterError("tool_radius", f"must be a number of mm > 0, got {r!r}")
        g = self.grid_step
        if not (isinstance(g, (int, float)) and math.isfinite(g) and 0.001 <= g <= 50):
            raise ParameterError("grid_step", f"must be in [0.001, 50] mm, got {g!r}")
        if not (math.isfinite(self.stock_allowance) and self.stock_allowance > 0):
            raise ParameterError("stock_allowance", "must be > 0 mm")


class NominalPart:
    """A labelled part with its exact-face kernels ready (built once, cached)."""

    def __init__(self, part: TestPart):
        self.part = part
        self.projector = Projector(part.faces, part.shape)
        fs = self.projector.fs
        # the extent from the exact vertices; OCC's boxes carry the shape tolerance (1e-7)
        # and would shift the grid off the part's corner. A curved face bulging past the
        # vertices (a cylinder's side) widens it.
        lo, hi = fs.vert_xyz.min(axis=0), fs.vert_xyz.max(axis=0)
        blo, bhi = fs.box[:, :3].min(axis=0), fs.box[:, 3:].max(axis=0)
        lo = np.where(blo < lo - 1e-6, blo, lo)
        hi = np.where(bhi > hi + 1e-6, bhi, hi)
        self.box = (*map(float, lo), *map(float, hi))
        self.face_ids = np.array([lab.id for lab in part.labels])
        self.face_features = np.array([lab.feature for lab in part.labels])
        self._droppers: dict[float, DropCutter] = {}

    def dropper(self, tool_radius: float) -> DropCutter:
        """The drop-cutter of a ball of this radius (its index built once per radius)."""
        key = round(float(tool_radius), 12)
        if key not in self._droppers:
            if len(self._droppers) >= 8:
                self._droppers.pop(next(iter(self._droppers)))
            self._droppers[key] = DropCutter(self.projector, key)
        return self._droppers[key]

    def drop(self, xs, ys, tool_radius: float) -> np.ndarray:
        """Drop-cutter heights of the ball centre at (xs, ys), NaN off the part (see
        service.dropcutter)."""
        return self.dropper(tool_radius).drop(xs, ys).z

    def nominal(self, xs: np.ndarray, ys: np.ndarray):
        """Nominal points of a grid (ny, nx): the height of the highest point of the solid on
        each vertical line (NaN where it misses the part), the face there (-1) and its outward
        normal (ny, nx, 3): the drop-cutter with R = 0."""
        X, Y = np.meshgrid(np.asarray(xs, float), np.asarray(ys, float))
        z, face, n = self.dropper(0.0).surface(X, Y)
        return z.reshape(X.shape), face.reshape(X.shape), n.reshape(*X.shape, 3)

    def nominal_sampled(self, xs: np.ndarray, ys: np.ndarray, tol: Tolerances = TOLERANCES):
        """The slow twin of `nominal`: sign changes of the distance along each line, sampled
        every tol.root_step and bisected (service.kernels.nominal)."""
        fs, r = self.projector.fs, self.projector.raster
        zn, fn, nz, _ = nominal_heights(np.ascontiguousarray(xs, dtype=np.float64), np.ascontiguousarray(ys, dtype=np.float64),
                                        fs.kind, fs.frame, fs.prm, fs.sgn, fs.box, fs.uv, fs.uper, fs.vper, fs.seg, fs.band,
                                        *r, fs.surf_id, fs.ns_int, fs.ns_knots, fs.ns_poles, fs.ns_seed, tol.root_step)
        return np.where(np.isfinite(zn), zn, np.nan), fn, nz


@lru_cache(maxsize=4)
def nominal_part(params: TestPartParams = TestPartParams()) -> NominalPart:
    try:
        return NominalPart(build_testpart(params))
    except ValueError as exc:
        raise GeometryError(str(exc)) from exc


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


def grid_axes(box, step: float, window=None) -> tuple[np.ndarray, np.ndarray]:
    """Grid lines from the part's lower corner, x_min + i g: grids of different steps nest."""
    x0, y0, x1, y1 = box[0], box[1], box[3], box[4]
    xs = x0 + step * np.arange(int(math.floor((x1 - x0) / step + 1e-9)) + 1)
    ys = y0 + step * np.arange(int(math.floor((y1 - y0) / step + 1e-9)) + 1)
    if window is not None:
        wx0, wy0, wx1, wy1 = window
        xs = xs[(xs >= wx0 - 1e-9) & (xs <= wx1 + 1e-9)]
        ys = ys[(ys >= wy0 - 1e-9) & (ys <= wy1 + 1e-9)]
    return xs, ys


def segments_of(path: Toolpath, tool_radius: float):
    """(a, b, rapid, end index) of the segments in ball centres; a single-point pass is a
    zero-length segment (the ball at rest)."""
    c = path.centers(tool_radius)
    idx_a, idx_b = path.segments()
    starts = np.nonzero(path.breaks)[0]
    ends = np.append(starts[1:], len(path)) - 1
    lone = starts[starts == ends]
    ia = np.concatenate([idx_a, lone])
    ib = np.concatenate([idx_b, lone])
    return np.ascontiguousarray(c[ia]), np.ascontiguousarray(c[ib]), path.rapid[ib].copy(), ib


def run_check(path: Toolpath, params: CheckParams, part: NominalPart | None = None,
              limits: CheckLimits = CheckLimits(), tol: Tolerances = TOLERANCES, progress=None,
              measure_memory: bool = False) -> CheckResult:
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
        raise LimitError("max_grid_points", f"the grid has {len(xs) * len(ys):,} points, over the limit of "
                         f"{limits.max_grid_points:,}: use a larger grid_step")
    a, b, rapid, seg_end = segments_of(path, R)
    if len(a) > limits.max_segments:
        raise LimitError("max_segments", f"the toolpath has {len(a):,} segments, over {limits.max_segments:,}")
    report(0.05, "z-buffer")
    g = params.grid_step
    z_feed, z_rapid, s_feed, s_rapid, pairs = zbuffer(a, b, rapid, R, xs[0], ys[0], g, len(xs), len(ys))
    counters["zbuffer_pairs"] = float(pairs)
    t = stage("z-buffer", t)
    z_stock = part.box[5] + params.stock_allowance
    z_all = np.minimum(z_feed, z_rapid)
    seg = np.where(z_rapid < z_feed, s_rapid, s_feed)
    uncut_grid = ~(z_all < z_stock)
    z_m = np.minimum(z_all, z_stock)
    # rapids that remove material the feed moves did not: a collision on a real machine
    rc = (z_rapid < np.minimum(z_feed, z_stock) - tol.rapid_cut)
    rapid_cuts = []
    if rc.any():
        segs, counts = np.unique(s_rapid[rc], return_counts=True)
        for s_, c_ in sorted(zip(segs, counts), key=lambda x: -x[1])[:50]:
            depth = float(np.max((np.minimum(z_feed, z_stock) - z_rapid)[rc & (s_rapid == s_)]))
            rapid_cuts.append({"line": int(path.line[seg_end[s_]]), "grid_points": int(c_), "depth": depth})
    report(0.35, "nominal heights")
    zn, fn, nn = part.nominal(xs, ys)
    nz = nn[..., 2]
    t = stage("nominal heights", t)
    hit = np.isfinite(zn)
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
        dropper = part.dropper(R)
        reach = ~dropper.blocked(N + R * nn[jj[kk], ii[kk]], tol.reach_slack)
        if reach.any():
            reach[reach] = ~dropper.blocked(proj.P[exc[reach]] + R * proj.n[exc[reach]], tol.reach_slack)
        st[exc[~reach]] = UNREACHABLE
    counters["reachability_checks"] = float(len(exc))
    t = stage("reachability", t)
    status[ev] = st
    seg_k = seg[jj, ii]
    line = np.where(seg_k >= 0, path.line[seg_end[np.maximum(seg_k, 0)]], 0)
    ij = np.column_stack([jj, ii])
    report(1.0, "done")
    return CheckResult(params, xs, ys, z_m, ij, zn[jj, ii], e, face, status, line, rapid_cuts, part,
                       timings, counters, len(path), len(a))
