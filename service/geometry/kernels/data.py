"""What the kernels take: a few named tuples of arrays (as pynndescent passes its FlatTree
into jitted code), each built once per part from `cad.faces.FaceSet`, instead of dozens of
positional arrays. numba types a namedtuple by its fields, so `surf.kind[f]` in a kernel
costs what `kind[f]` did. The fields keep FaceSet's meaning and units (mm, radians)."""

from __future__ import annotations

from collections import namedtuple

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
Nurbs = namedtuple("Nurbs", ["surf_id", "s_int", "s_knots", "s_poles", "s_seed", "c_int", "c_knots", "c_poles"])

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
    return Nurbs(fs.surf_id, fs.ns_int, fs.ns_knots, fs.ns_poles, fs.ns_seed, fs.nc_int, fs.nc_knots, fs.nc_poles)
