"""What the report page's 3D viewer draws (`view.json`): the part's top as the grid sees it —
each vertex a grid point on its exact nominal face, with its deviation, status, face and the
toolpath line that machined it — as a regular lattice the browser triangulates.

A browser draws a few hundred thousand vertices smoothly, a whole-part grid at 0.1 mm has four
million points: the lattice then keeps one point of each s x s block, and the one it keeps is
the block's worst (the deepest gouge, else the largest excess past the band, else the largest
|e|), so that a gouge one grid point wide still shows. The arrays travel as base64 of little-endian typed arrays:
one JSON document, a quarter of the size of the same numbers written out."""

from __future__ import annotations

import base64
import math

import numpy as np

from service.check.statuses import EXCESS, GOUGE, IN_BAND, STATUSES, UNREACHABLE
from service.geometry.grid import stride_for

MAX_VERTICES = 250_000
OFF_PART = 255  # status byte of a lattice vertex with no grid point on the part


def badness(e: np.ndarray, status: np.ndarray, band) -> np.ndarray:
    """Per grid point on the part, the key by which a block chooses its point: gouges first (by
    depth past the band: a gouge cannot be machined away, excess can), then excess past the
    band, then the other evaluated points (by |e|), then the rest."""
    e = np.asarray(e, np.float64)
    st = np.asarray(status)
    over = np.zeros(len(e))
    over[st == EXCESS] = e[st == EXCESS] - band.upper
    over[st == GOUGE] = band.lower - e[st == GOUGE]
    evaluated = np.isin(st, (IN_BAND, EXCESS, GOUGE, UNREACHABLE)) & np.isfinite(e)
    key = np.full(len(e), -1.0)  # uncut, not checkable: chosen only where nothing was judged
    key[evaluated] = np.minimum(np.abs(e[evaluated]), 1e3)
    for status_, base in ((EXCESS, 2e3), (GOUGE, 4e3)):
        out = (st == status_) & (over > 0)
        key[out] = base + np.minimum(over[out], 1e3)
    return key


def choose(res, s: int) -> tuple[np.ndarray, int, int]:
    """For each s x s block of the grid, the index (into the report's points) of its worst point,
    -1 where the block has none; and the lattice's shape (mx, my)."""
    key = badness(res.e, res.status, res.params.band)
    return choose_blocks(key, res.ij[:, 0], res.ij[:, 1], len(res.ys), len(res.xs), s)


def choose_blocks(key: np.ndarray, jj: np.ndarray, ii: np.ndarray, ny: int, nx: int, s: int):
    """choose on arrays: points (row jj, column ii) of an ny × nx grid and their keys."""
    my, mx = math.ceil(ny / s), math.ceil(nx / s)
    keys = np.full((my * s, mx * s), -np.inf)
    index = np.full((my * s, mx * s), -1, np.int64)
    keys[jj, ii] = key
    index[jj, ii] = np.arange(len(jj))
    # blocks as the last axis: (my, mx, s*s)
    kb = keys.reshape(my, s, mx, s).transpose(0, 2, 1, 3).reshape(my, mx, s * s)
    ib = index.reshape(my, s, mx, s).transpose(0, 2, 1, 3).reshape(my, mx, s * s)
    best = np.argmax(kb, axis=2)  # the first of equal keys: deterministic
    chosen = np.take_along_axis(ib, best[..., None], axis=2)[..., 0]
    return chosen.reshape(-1), mx, my


def choose_reference(res, s: int) -> tuple[np.ndarray, int, int]:
    """choose's slow twin: a loop over the blocks, each scanned point by point."""
    ny, nx = len(res.ys), len(res.xs)
    my, mx = math.ceil(ny / s), math.ceil(nx / s)
    key = badness(res.e, res.status, res.params.band)
    where = {(int(j), int(i)): k for k, (j, i) in enumerate(res.ij)}
    chosen = np.full(my * mx, -1, np.int64)
    for bj in range(my):
        for bi in range(mx):
            best, best_key = -1, -np.inf
            for j in range(bj * s, min(ny, bj * s + s)):
                for i in range(bi * s, min(nx, bi * s + s)):
                    k = where.get((j, i))
                    if k is not None and key[k] > best_key:
                        best, best_key = k, key[k]
            chosen[bj * mx + bi] = best
    return chosen, mx, my


def _b64(a: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()).decode()


def view_data(res, verdict: str = "", max_vertices: int = MAX_VERTICES) -> dict:
    """The viewer's document: lattice shape, then per vertex x, y, z (nominal, mm), e (mm, NaN
    where not judged), status (index into `statuses`, 255 off the part), face (index into
    `faces`, -1), toolpath line (0 when none)."""
    ny, nx = len(res.ys), len(res.xs)
    s = stride_for(nx, ny, max_vertices)
    chosen, mx, my = choose(res, s)
    have = chosen >= 0
    k = np.maximum(chosen, 0)
    jj, ii = res.ij[k, 0], res.ij[k, 1]
    nan = np.float64("nan")
    x = np.where(have, res.xs[ii], nan)
    y = np.where(have, res.ys[jj], nan)
    z = np.where(have, np.asarray(res.z_nominal)[k], nan)
    e = np.where(have, np.asarray(res.e)[k], nan)
    status = np.where(have, np.asarray(res.status)[k], OFF_PART).astype(np.uint8)
    face = np.where(have, np.asarray(res.face)[k], -1).astype(np.int16)
    line = np.where(have, np.asarray(res.line)[k], 0).astype(np.int32)
    band = res.params.band
    return {
        "format": "millcert-view/1",
        "verdict": verdict,
        "band": {"lower": band.lower, "upper": band.upper},
        # of the check's grid (a raster's cell is itself the worst of stride × stride points)
        "grid_step": res.params.grid_step / getattr(res.params, "stride", 1),
        "stride": s * getattr(res.params, "stride", 1),
        "nx": mx,
        "ny": my,
        "statuses": list(STATUSES),
        "faces": [str(f) for f in res.part.face_ids],
        "features": [str(f) for f in res.part.face_features],
        "arrays": {
            "x": _b64(x, "f4"),
            "y": _b64(y, "f4"),
            "z": _b64(z, "f4"),
            "e": _b64(e, "f4"),
            "status": _b64(status, "u1"),
            "face": _b64(face, "i2"),
            "line": _b64(line, "i4"),
        },
    }
