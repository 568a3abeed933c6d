"""What the kernels take: a few named tuples of arrays (as pynndescent passes its FlatTree
into jitted code), each built once per part from `cad.faces.FaceSet`, instead of dozens of
positional arrays. numba types a namedtuple by its fields, so `surf.kind[f]` in a kernel
costs what `kind[f]` did. The fields keep FaceSet's meaning and units (mm, radians)."""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

# the surfaces: kind (F,) int64 (cad.kinds), frame (F, 4, 3) origin X Y Z, prm (F, 2),
# sgn (F,) outward = sgn * Su x Sv, box (F, 6), uv (F, 4) bounds, uper/vper (F,) periods
Surfaces = namedtuple("Surfaces", ["kind", "frame", "prm", "sgn", "box", "uv", "uper", "vper"])

# the trimming in UV: seg (S, 5) and band (F,) from FaceSet, and the per-face cell raster
# of kernels.trim.build_raster (dims, cell_start, state, centre_in, count, members)
Trims = namedtuple("Trims", ["seg", "band", "dims", "cell_start", "state", "centre_in", "count", "members"])

# the boundary: edges (kind, geo, the two faces, box, end vertices), vertices (xyz and
# angle-weighted pseudo-normal), and each face's edges (CSR)
Edges = namedtuple(
    "Edges", ["kind", "geo", "faces", "box", "verts", "vert_xyz", "vert_pn", "face_edges", "face_edge_start"]
)

# packed NURBS: per face its surface id (-1), the surfaces (ints, knots, poles, seed grid)
# and the curves of the edges (ints, knots, poles); see cad.faces
# s_block: per surface, per block of SEED_BLOCK × SEED_BLOCK seeds, a ball that holds them
# (centre xyz, radius): the projection's nearest seed, found without visiting every seed
Nurbs = namedtuple(
    "Nurbs", ["surf_id", "s_int", "s_knots", "s_poles", "s_seed", "s_block", "c_int", "c_knots", "c_poles"]
)
SEED_BLOCK = 6  # seeds per side of a block (cad.faces.NURBS_SEEDS = 24: 4 × 4 blocks)

# an XY index (geometry.grid.xy_index): grid = [x0, y0, cell, nx, ny(, reach)], and per
# cell its members (CSR: start (nx ny + 1,), members)
Index = namedtuple("Index", ["grid", "start", "members"])

# the drop-cutter's items, highest box top first: type (cad.kinds FACE/EDGE/VERTEX), the
# face, edge or vertex index, box (k, 6), and per NURBS face its offset seed grid
Items = namedtuple("Items", ["type", "idx", "box", "seed_off"])

# per-thread scratch of the projection of one point: lb (F,), inside (F,) bool, P, n (3,)
Scratch = namedtuple("Scratch", ["lb", "inside", "P", "n"])


def surfaces_of(fs) -> Surfaces:
    return Surfaces(fs.kind, fs.frame, fs.prm, fs.sgn, fs.box, fs.uv, fs.uper, fs.vper)


def edges_of(fs) -> Edges:
    return Edges(
        fs.edge_kind,
        fs.edge_geo,
        fs.edge_faces,
        fs.edge_box,
        fs.edge_verts,
        fs.vert_xyz,
        fs.vert_pn,
        fs.face_edges,
        fs.face_edge_start,
    )


def nurbs_of(fs) -> Nurbs:
    return Nurbs(
        fs.surf_id, fs.ns_int, fs.ns_knots, fs.ns_poles, fs.ns_seed, seed_blocks(fs.ns_seed), fs.nc_int, fs.nc_knots,
        fs.nc_poles,
    )  # fmt: skip


def seed_blocks(seeds: np.ndarray) -> np.ndarray:
    """(NS, B, 4): per surface's seed grid (NS, n × n, 5: u, v, x, y, z, u-major), per block
    of SEED_BLOCK × SEED_BLOCK seeds, the centre of their box and a radius past the farthest
    (by a nanometre: |q − centre| − radius is then never above the distance to any of them)."""
    ns, k = seeds.shape[0], seeds.shape[1]
    n = int(round(math.sqrt(k)))
    if n * n != k or n % SEED_BLOCK:
        raise ValueError(f"a seed grid of {k} points is not n × n with n a multiple of {SEED_BLOCK}")
    nb = n // SEED_BLOCK
    xyz = seeds[:, :, 2:5].reshape(ns, n, n, 3)
    out = np.zeros((ns, nb * nb, 4))
    for bu in range(nb):
        for bv in range(nb):
            blk = xyz[:, bu * SEED_BLOCK : (bu + 1) * SEED_BLOCK, bv * SEED_BLOCK : (bv + 1) * SEED_BLOCK].reshape(
                ns, SEED_BLOCK * SEED_BLOCK, 3
            )
            if not ns:  # a solid without NURBS surfaces
                continue
            c = 0.5 * (blk.min(axis=1) + blk.max(axis=1))
            r = np.sqrt(((blk - c[:, None, :]) ** 2).sum(axis=2)).max(axis=1)
            out[:, bu * nb + bv, :3] = c
            out[:, bu * nb + bv, 3] = r * (1 + 1e-9) + 1e-6
    return out
