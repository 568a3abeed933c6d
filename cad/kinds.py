"""The kinds the exact-face description is made of, named once: `cad.faces` writes them into
its arrays, the numba kernels of `service.geometry.kernels` switch on them (as OpenCAMLib's
CCType names what a cutter touches). Plain ints, so that numba folds them into constants.
"""

from __future__ import annotations

# surface kinds (FaceSet.kind): the canonical ones in closed form, any other as a NURBS
PLANE, CYLINDER, CONE, SPHERE, TORUS, NURBS = range(6)
SURFACE_KINDS = ("plane", "cylinder", "cone", "sphere", "torus", "bspline")

# edge kinds (FaceSet.edge_kind)
E_LINE, E_CIRCLE, E_NURBS = range(3)

# what a point's nearest point, or a cutter's contact, lies on (the projection's support,
# the drop-cutter's item): a face's interior, an edge's, or a vertex
FACE, EDGE, VERTEX = range(3)
CONTACT_KINDS = ("face", "edge", "vertex")

# the cutters' shapes (service.toolpath.cutters.Tool.shape), and the fields of the row of floats
# a kernel takes for a tool (Tool.row()): its shape, its cutting radius R, the radius of its
# flat end, its corner radius (bull-nose; a ball's R, a tapered tool's tip radius), where its
# cone starts (ρ_t) and its height above the tip there (h_t), the cone's slope (1 / tan α:
# the taper's half-angle, a drill's half point angle), and how far from the axis it cuts
BALL, FLAT, BULL, TAPERED, DRILL = range(5)
CUTTER_SHAPES = ("ball", "flat", "bull", "tapered", "drill")
# and, for the kernels only, a ball whose moves are given by its centre (the paper's Z-buffer)
CENTRED_BALL = 5
T_SHAPE, T_R, T_FLAT, T_CORNER, T_RHO_T, T_H_T, T_SLOPE, T_REACH = range(8)
TOOL_ROW = 8
