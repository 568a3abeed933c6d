"""The test part of Thiebaut, Lartigue & Duc (1999) as an exact, labelled B-rep.

`build_testpart(params)` returns one valid solid whose every face carries a label
`<feature id>:<role>[:<k>]` (docs/contract.md). Features are built in place as
*pieces* (solids whose faces have roles), then merged onto the block by one labelled fuse and
one labelled cut whose OCC history carries the roles to the result faces.
`build_surface_model(params)` returns the surface-model variant, where the type-2 defects are
true CAD defects (gaps, overlap, missing face, crossing faces).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

from OCP.BRep import BRep_Builder
from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut, BRepAlgoAPI_Fuse
from OCP.TopAbs import TopAbs_FACE, TopAbs_SOLID
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopoDS import TopoDS, TopoDS_Face, TopoDS_Shape, TopoDS_Shell
from OCP.TopTools import TopTools_IndexedMapOfShape, TopTools_ListOfShape

from cad import occ
from cad.errors import CadError
from cad.layout import (
    CROSSING_ANGLE,
    FEATURE_BY_ID,
    FEATURES,
    OVERLAP_RISE,
    Feature,
    TestPartParams,
    layout,
)
from cad.pieces import Piece, pad_geometry, pieces


@dataclass(frozen=True)
class FaceLabel:
    id: str  # "<feature>:<role>[:<k>]"
    feature: str
    role: str
    kind: str  # plane, cylinder, cone, sphere, torus, bspline, ...
    defect_type: int | None


@dataclass
class TestPart:
    """A labelled B-rep: `faces[i]` carries `labels[i]`."""

    __test__ = False

    params: TestPartParams
    shape: TopoDS_Shape
    faces: list[TopoDS_Face]
    labels: list[FaceLabel]
    features: tuple[Feature, ...] = FEATURES
    is_solid: bool = True
    _index: dict[str, int] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._index = {lab.id: i for i, lab in enumerate(self.labels)}

    def face(self, face_id: str) -> TopoDS_Face:
        return self.faces[self._index[face_id]]

    def label(self, face_id: str) -> FaceLabel:
        return self.labels[self._index[face_id]]

    def faces_of(self, feature_id: str) -> list[FaceLabel]:
        return [lab for lab in self.labels if lab.feature == feature_id]


# ---------------------------------------------------------------------------- labelled booleans


def _shape_list(shapes) -> TopTools_ListOfShape:
    lst = TopTools_ListOfShape()
    for s in shapes:
        lst.Append(s)
    return lst


def _labelled_boolean(
    op, args: list[tuple[TopoDS_Shape, list[str]]], tools: list[tuple[TopoDS_Shape, list[str]]], what: str
):
    """Run one Fuse/Cut with history; return the result and the base label of every face.

    `args` and `tools` are (shape, base label per face in `occ.faces` order).
    """
    op.SetArguments(_shape_list(s for s, _ in args))
    op.SetTools(_shape_list(s for s, _ in tools))
    op.SetToFillHistory(True)
    op.SetRunParallel(False)  # deterministic face order
    op.Build()
    if not op.IsDone():
        raise CadError(f"{what} failed")
    result = op.Shape()
    fmap = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(result, TopAbs_FACE, fmap)
    labels: dict[int, str] = {}
    conflicts = []
    for shape, names in [*args, *tools]:
        for f, name in zip(occ.faces(shape), names, strict=True):
            if op.IsDeleted(f):
                continue
            mods = list(op.Modified(f))
            for c in mods or [f]:
                idx = fmap.FindIndex(c)
                if idx == 0:
                    continue
                if labels.setdefault(idx, name) != name:
                    conflicts.append((labels[idx], name))
    if conflicts:
        raise CadError(f"{what}: faces with two labels: {conflicts[:5]}")
    missing = fmap.Extent() - len(labels)
    if missing:
        raise CadError(f"{what}: {missing} result faces have no label")
    result_faces = [TopoDS.Face_s(fmap.FindKey(i)) for i in range(1, fmap.Extent() + 1)]
    return result, result_faces, [labels[i] for i in range(1, fmap.Extent() + 1)]


def _finish_labels(face_list: list[TopoDS_Face], bases: list[str]) -> tuple[list[TopoDS_Face], list[FaceLabel]]:
    """Suffix the base labels shared by several faces with :k, ordered by centroid, and order
    the faces by feature (spec order) then label."""
    groups: dict[str, list[int]] = {}
    for i, b in enumerate(bases):
        groups.setdefault(b, []).append(i)
    ids = [""] * len(bases)
    for b, idx in groups.items():
        if len(idx) == 1:
            ids[idx[0]] = b
            continue
        keyed = sorted(idx, key=lambda i: tuple(round(c, 6) for c in occ.centroid(face_list[i])))
        for k, i in enumerate(keyed, start=1):
            ids[i] = f"{b}:{k}"
    order = {f.id: n for n, f in enumerate(FEATURES)}
    labels = []
    for f, fid in zip(face_list, ids, strict=True):
        feature, role = fid.split(":", 1)
        labels.append(FaceLabel(fid, feature, role, occ.surface_kind(f), FEATURE_BY_ID[feature].defect_type))
    perm = sorted(range(len(labels)), key=lambda i: (order[labels[i].feature], _natural(labels[i].id)))
    return [face_list[i] for i in perm], [labels[i] for i in perm]


def _natural(s: str):
    return [int(t) if t.isdigit() else t for t in s.replace(":", " : ").split()]


def _base_labels(p: Piece) -> list[str]:
    return [f"{p.feature}:{role}" for role in p.roles]


@lru_cache(maxsize=8)
def build_testpart(params: TestPartParams = TestPartParams()) -> TestPart:
    """The test part as one valid, labelled solid. Cached per parameters (treat as read-only)."""
    ps = pieces(params)
    adds = [(p.shape, _base_labels(p)) for p in ps if p.op == "add"]
    cuts = [(p.shape, _base_labels(p)) for p in ps if p.op == "cut"]
    fused, fused_faces, fused_names = _labelled_boolean(BRepAlgoAPI_Fuse(), adds[:1], adds[1:], "fuse of the features")
    solid, result_faces, names = _labelled_boolean(
        BRepAlgoAPI_Cut(), [(fused, fused_names)], cuts, "cut of the grooves and pockets"
    )
    solid = _single_solid(solid)
    if not occ.is_valid(solid):
        raise CadError("the test part is not a valid solid")
    face_list, labels = _finish_labels(result_faces, names)
    return TestPart(params, solid, face_list, labels)


def _single_solid(shape: TopoDS_Shape) -> TopoDS_Shape:

    exp = TopExp_Explorer(shape, TopAbs_SOLID)
    solids = []
    while exp.More():
        solids.append(exp.Current())
        exp.Next()
    if len(solids) != 1:
        raise CadError(f"the test part has {len(solids)} solids, expected one")
    return TopoDS.Solid_s(solids[0])


# ---------------------------------------------------------------------------- surface model


@lru_cache(maxsize=8)
def build_surface_model(params: TestPartParams = TestPartParams()) -> TestPart:
    """The surface-model variant: the solid's faces, except that the type-2 pad top is made
    of faces with real gaps between them, an overlap, a missing face for the holes and two
    crossing faces extended past their ridge."""
    part = build_testpart(params)
    r = params.tool_radius
    x0, y0, x1, y1 = layout(r)["discontinuity.pad"]
    g = pad_geometry(r, x0, y0)
    top = g["top"]
    drop = {"discontinuity.crossing", "discontinuity.hole", "discontinuity.gap", "discontinuity.overlap"}
    kept = [
        (f, lab.id)
        for f, lab in zip(part.faces, part.labels, strict=True)
        if lab.feature not in drop and lab.id.split(":")[:2] != ["discontinuity.pad", "top"]
    ]
    new: list[tuple[TopoDS_Face, str]] = []
    # crossing: each plane extended 1R past the ridge (horizontally), so they cross
    ext, slope = r, math.tan(math.radians(CROSSING_ANGLE))
    xr = g["ridge_x"]
    za = lambda x: top + (x - x0) * slope
    zb = lambda x: top + (g["crossing_x1"] - x) * slope
    new.append(
        (
            occ.polygon_face(
                [(x0, y0, top), (xr + ext, y0, za(xr + ext)), (xr + ext, y1, za(xr + ext)), (x0, y1, top)]
            ),
            "discontinuity.crossing:plane:-x",
        )
    )
    new.append(
        (
            occ.polygon_face(
                [
                    (xr - ext, y0, zb(xr - ext)),
                    (g["crossing_x1"], y0, top),
                    (g["crossing_x1"], y1, top),
                    (xr - ext, y1, zb(xr - ext)),
                ]
            ),
            "discontinuity.crossing:plane:+x",
        )
    )
    # hole: the pad top from the crossing to the first gap, the pockets missing (no walls)
    (c1, w1), (c2, w2), (c3, w3) = g["gaps"]
    plate = occ.polygon_face(
        [(g["crossing_x1"], y0, top), (c1 - w1 / 2, y0, top), (c1 - w1 / 2, y1, top), (g["crossing_x1"], y1, top)]
    )
    for cx, cy, s in g["pockets"]:
        hole = occ.prism(
            occ.polygon_face(
                [
                    (cx - s / 2, cy - s / 2, top - 1),
                    (cx + s / 2, cy - s / 2, top - 1),
                    (cx + s / 2, cy + s / 2, top - 1),
                    (cx - s / 2, cy + s / 2, top - 1),
                ]
            ),
            (0, 0, 2),
        )
        plate = occ.faces(BRepAlgoAPI_Cut(plate, hole).Shape())[0]
    new.append((plate, "discontinuity.hole:top"))
    # gaps: strips between the slots; the last strip is the lower face of the overlap
    xo_upper, xo_lower_end = g["overlap"]
    strips = [(c1 + w1 / 2, c2 - w2 / 2), (c2 + w2 / 2, c3 - w3 / 2)]
    for k, (a, b) in enumerate(strips, start=1):
        new.append(
            (occ.polygon_face([(a, y0, top), (b, y0, top), (b, y1, top), (a, y1, top)]), f"discontinuity.gap:strip:{k}")
        )
    new.append(
        (
            occ.polygon_face(
                [(c3 + w3 / 2, y0, top), (xo_lower_end, y0, top), (xo_lower_end, y1, top), (c3 + w3 / 2, y1, top)]
            ),
            "discontinuity.overlap:lower",
        )
    )
    zu = top + OVERLAP_RISE
    new.append(
        (
            occ.polygon_face([(xo_upper, y0, zu), (x1, y0, zu), (x1, y1, zu), (xo_upper, y1, zu)]),
            "discontinuity.overlap:upper",
        )
    )
    all_faces = kept + new
    # all faces in one open shell, not sewn: STEP writes a shell-based surface model and
    # XCAF keeps every face name (bare faces in a compound lose some of them)
    shell = TopoDS_Shell()
    builder = BRep_Builder()
    builder.MakeShell(shell)
    for f, _ in all_faces:
        builder.Add(shell, f)
    labels = []
    for f, fid in all_faces:
        feature, role = fid.split(":", 1)
        labels.append(FaceLabel(fid, feature, role, occ.surface_kind(f), FEATURE_BY_ID[feature].defect_type))
    return TestPart(params, shell, [f for f, _ in all_faces], labels, is_solid=False)
