"""The statistics of a report, gathered as the points come: counts per status, the deviation's
min, max, mean, standard deviation and RMS, the largest gouge and excess and the worst
exceedance, per face, per feature and over the whole part; and the worst points.

Points are added in the grid's row order, a chunk at a time (a tile of rows, or a slice of a
whole result): each total is a sequential sum over the points in that order (Welford's update
for the variance), carried from chunk to chunk, so the figures do not depend on where the
chunks are cut — a tiled report's JSON is the untiled one's, bit for bit — and memory does not
depend on the grid. `tally_reference` is the slow twin (a Python loop over the points).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from service.check.statuses import EXCESS, GOUGE, IN_BAND, STATUSES, UNCUT, UNREACHABLE

EVALUATED = (IN_BAND, EXCESS, GOUGE, UNREACHABLE)
WORST_POINTS = 25
# state columns of a group (floats): S, Q, mean, M2, min, max, min gouge, max excess, worst
S, Q, MEAN, M2, LO, HI, LO_GOUGE, HI_EXCESS, WORST = range(9)


@njit(cache=True)
def _add_points(face, feat_of_face, n_faces, status, e, over, counts, n, f):
    """Each point into its face's group, its feature's (n_faces + feature) and the whole
    part's (the last): counts (G, 6), n (G,) evaluated points, f (G, 9) the float state."""
    total = counts.shape[0] - 1
    for k in range(face.shape[0]):
        st = status[k]
        x = e[k]
        ev = st <= UNREACHABLE  # EVALUATED: the statuses before it
        fc = face[k]
        for which in range(3):
            if which == 0:
                if fc < 0:
                    continue
                g = fc
            elif which == 1:
                if fc < 0:
                    continue
                g = n_faces + feat_of_face[fc]
            else:
                g = total
            counts[g, st] += 1
            if over[k] > f[g, WORST]:
                f[g, WORST] = over[k]
            if not ev:
                continue
            n[g] += 1
            f[g, S] += x
            f[g, Q] += x * x
            delta = x - f[g, MEAN]
            f[g, MEAN] += delta / n[g]
            f[g, M2] += delta * (x - f[g, MEAN])
            f[g, LO] = min(f[g, LO], x)
            f[g, HI] = max(f[g, HI], x)
            if st == GOUGE:
                f[g, LO_GOUGE] = min(f[g, LO_GOUGE], x)
            if st == EXCESS:
                f[g, HI_EXCESS] = max(f[g, HI_EXCESS], x)


def exceedance(e: np.ndarray, status: np.ndarray, lower: float, upper: float) -> np.ndarray:
    """How far past the band each point is (mm; 0 for a point not in excess or gouge)."""
    x = np.zeros(len(e))
    m = status == EXCESS
    x[m] = e[m] - upper
    m = status == GOUGE
    x[m] = lower - e[m]
    return x


@dataclass
class Chunk:
    """Points of a check in the grid's row order: (k,) each, mm; e NaN where not evaluated,
    face -1 where none, line 0 and tool -1 where no segment made the point."""

    jj: np.ndarray
    ii: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z_machined: np.ndarray
    z_nominal: np.ndarray
    e: np.ndarray
    face: np.ndarray
    status: np.ndarray
    line: np.ndarray
    tool: np.ndarray | None


WORST_FIELDS = ("x", "y", "z_machined", "z_nominal", "e", "face", "status", "line", "tool")


class Tally:
    """The report's statistics over the chunks added so far."""

    def __init__(self, face_features, lower: float, upper: float):
        self.feature_ids = list(dict.fromkeys(str(f) for f in face_features))
        self.n_faces = len(face_features)
        self.feat_of_face = np.array([self.feature_ids.index(str(f)) for f in face_features], np.int64)
        self.lower, self.upper = lower, upper
        groups = self.n_faces + len(self.feature_ids) + 1
        self.counts = np.zeros((groups, len(STATUSES)), np.int64)
        self.n = np.zeros(groups, np.int64)
        self.f = np.zeros((groups, 9))
        self.f[:, [LO, LO_GOUGE]] = np.inf
        self.f[:, [HI, HI_EXCESS]] = -np.inf
        self.points = 0
        self.worst: dict[str, np.ndarray] = {}  # WORST_FIELDS and "over", "index": the worst so far

    def add(self, c: Chunk) -> None:
        status = np.ascontiguousarray(c.status, np.int64)
        e = np.ascontiguousarray(c.e, np.float64)
        face = np.ascontiguousarray(c.face, np.int64)
        over = exceedance(e, status, self.lower, self.upper)
        _add_points(face, self.feat_of_face, self.n_faces, status, e, over, self.counts, self.n, self.f)
        # the worst points: the chunk's best candidates, then the running list's and theirs
        # sorted together (stable: of equal exceedance, the earlier point first, as untiled)
        # (the points past the band only, and of them those at or above the WORST_POINTS-th
        # largest: a sort of the whole chunk was a tenth of a 0.1 mm report's tally)
        pos = np.flatnonzero(over > 0)
        if len(pos) > WORST_POINTS:
            kth = np.partition(over[pos], len(pos) - WORST_POINTS)[len(pos) - WORST_POINTS]
            pos = pos[over[pos] >= kth]
        top = pos[np.argsort(-over[pos], kind="stable")[:WORST_POINTS]]
        tool = c.tool if c.tool is not None else np.full(len(e), -1, np.int64)
        new = {name: np.asarray(getattr(c, name) if name != "tool" else tool)[top] for name in WORST_FIELDS}
        new["over"], new["index"] = over[top], self.points + top
        if self.worst:
            new = {k: np.concatenate([self.worst[k], v]) for k, v in new.items()}
            keep = np.argsort(-new["over"], kind="stable")[:WORST_POINTS]
            new = {k: v[keep] for k, v in new.items()}
        self.worst = new
        self.points += len(e)

    def stats(self, g: int, with_worst: bool = True) -> dict:
        """The figures of group g (a face, n_faces + a feature, or -1: the whole part)."""
        counts, n, f = self.counts[g], int(self.n[g]), self.f[g]
        out: dict = {"evaluated": n, **{name: int(counts[k]) for k, name in enumerate(STATUSES)}}
        if n:
            out.update(
                {
                    "min": _finite(f[LO]),
                    "max": _finite(f[HI]),
                    "mean": _finite(f[S] / n),
                    "std": _finite(math.sqrt(max(0.0, f[M2] / n))),
                    "rms": _finite(math.sqrt(f[Q] / n)),
                    "largest_gouge": _finite(-f[LO_GOUGE]) if counts[GOUGE] else 0.0,
                    "largest_excess": _finite(f[HI_EXCESS]) if counts[EXCESS] else 0.0,
                    "share_in_band": counts[IN_BAND] / n,
                }
            )
        else:
            out.update(dict.fromkeys(("min", "max", "mean", "std", "rms"), None))
            out.update({"largest_gouge": 0.0, "largest_excess": 0.0, "share_in_band": None})
        out["verdict"] = verdict_of(counts, n)
        if with_worst:
            out["worst_exceedance"] = float(f[WORST])
        return out


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def verdict_of(counts: np.ndarray, evaluated: int) -> str:
    """certified: some points evaluated, none out of the band, none left uncut (a verdict is
    never better than the evidence); not_checked: no point to judge by (a vertical face, a
    feature left out of the check)."""
    if counts[EXCESS] or counts[GOUGE] or counts[UNCUT]:
        return "not_certified"
    return "certified" if evaluated else "not_checked"


def tally_reference(face_features, lower: float, upper: float, e, status, face) -> list[dict]:
    """The slow twin of Tally's figures: every group's points gathered, then numpy's mean and
    standard deviation (two passes) and Python's min and max; [faces..., features..., whole]."""
    feature_ids = list(dict.fromkeys(str(f) for f in face_features))
    e, status, face = np.asarray(e, float), np.asarray(status, np.int64), np.asarray(face, np.int64)
    over = exceedance(e, status, lower, upper)
    feat = np.array([feature_ids.index(str(face_features[f])) if f >= 0 else -1 for f in face])
    masks = [face == k for k in range(len(face_features))]
    masks += [feat == k for k in range(len(feature_ids))]
    masks.append(np.ones(len(e), bool))
    out = []
    for m in masks:
        st, ee = status[m], e[m]
        ev = np.isin(st, EVALUATED)
        x = ee[ev]
        counts = np.bincount(st, minlength=len(STATUSES))
        d: dict = {"evaluated": int(ev.sum()), **{name: int(counts[k]) for k, name in enumerate(STATUSES)}}
        if len(x):
            d.update(
                {
                    "min": min(x.tolist()),
                    "max": max(x.tolist()),
                    "mean": float(np.mean(x)),
                    "std": float(np.std(x)),
                    "rms": math.sqrt(float(np.mean(x * x))),
                    "largest_gouge": -float(x[st[ev] == GOUGE].min()) if counts[GOUGE] else 0.0,
                    "largest_excess": float(x[st[ev] == EXCESS].max()) if counts[EXCESS] else 0.0,
                    "share_in_band": counts[IN_BAND] / len(x),
                }
            )
        d["worst_exceedance"] = float(over[m].max()) if m.any() else 0.0
        d["verdict"] = verdict_of(counts, len(x))
        out.append(d)
    return out
