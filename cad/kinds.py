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
