"""Exports: STEP compared by re-import (faces, labels, volume), STL by an independent mesh
library, the feature map by its own numbers."""

import json

import numpy as np
import pytest
import trimesh

from cad import occ
from cad.export import feature_map, mesh, read_step, stl_bytes, write_step, write_stl
from cad.layout import TestPartParams
from cad.testpart import build_surface_model


def test_step_reimport_keeps_faces_labels_and_volume(part, tmp_path):
    path = tmp_path / "model.step"
    write_step(part, path)
    text = path.read_text(errors="replace")
    assert "AUTOMOTIVE_DESIGN" in text  # AP214
    assert "SI_UNIT(.MILLI.,.METRE.)" in text
    imp = read_step(path)
    assert occ.is_valid(imp.shape)
    assert len(occ.faces(imp.shape)) == len(part.faces)
    assert sorted(n for _, n in imp.face_names) == sorted(lab.id for lab in part.labels)
    assert occ.volume(imp.shape) == pytest.approx(occ.volume(part.shape), rel=1e-6)
    # names sit on the right faces: same kind and area as the original
    by_id = {lab.id: (lab.kind, occ.area(f)) for f, lab in zip(part.faces, part.labels, strict=True)}
    for f, name in imp.face_names:
        kind, area = by_id[name]
        assert occ.surface_kind(f) == kind, name
        assert occ.area(f) == pytest.approx(area, rel=1e-6), name


def test_butterfly_orientation_survives_step(part, tmp_path):
    path = tmp_path / "model.step"
    write_step(part, path)
    names = {n: f for f, n in read_step(path).face_names}
    from OCP.BRepTools import BRepTools

    for role in ("patch:up", "patch:down"):
        f = names[f"normal.butterfly:{role}"]
        u0, u1, v0, v1 = BRepTools.UVBounds_s(f)
        assert occ.outward_normal(f, (u0 + u1) / 2, (v0 + v1) / 2)[2] > 0.99


def test_surface_model_step_keeps_its_faces(tmp_path):
    sm = build_surface_model(TestPartParams(5.0))
    path = tmp_path / "surfaces.step"
    write_step(sm, path)
    imp = read_step(path)
    assert sorted(n for _, n in imp.face_names) == sorted(lab.id for lab in sm.labels)


@pytest.mark.parametrize("tol, angle", [(0.01, 5.0), (0.05, 10.0), (0.1, 20.0)])  # (0.05, 10): holes at the butterfly
def test_stl_is_watertight_and_has_the_volume(part, tmp_path, tol, angle):
    path = tmp_path / "model.stl"
    m = write_stl(part, path, tol, angle)
    tm = trimesh.load(path, file_type="stl")
    assert tm.is_watertight and tm.is_winding_consistent
    assert len(tm.faces) == len(m.triangles)
    assert (tm.area_faces > 0).all()  # no zero-area triangle
    assert tm.volume == pytest.approx(occ.volume(part.shape), rel=1e-3)


def test_finer_stl_is_closer(part):
    vol = occ.volume(part.shape)
    coarse = mesh(part, 0.1, 20.0)
    fine = mesh(part, 0.005, 5.0)

    def v(m):
        return trimesh.Trimesh(m.vertices, m.triangles, process=False).volume

    assert abs(v(fine) - vol) < abs(v(coarse) - vol)


def test_stl_rejects_bad_tolerance(part):
    with pytest.raises(ValueError, match="tolerance"):
        mesh(part, 0.0)
    with pytest.raises(ValueError, match="angle"):
        mesh(part, 0.01, 0.0)


def test_binary_stl_layout(part):
    m = mesh(part, 0.1, 20.0)
    data = stl_bytes(m)
    n = int(np.frombuffer(data[80:84], "<u4")[0])
    assert n == len(m.triangles) and len(data) == 84 + 50 * n


def test_feature_map_points_and_normals(part):
    fm = feature_map(part)
    assert len(fm["faces"]) == len(part.faces)
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
    from OCP.BRepClass3d import BRepClass3d_SolidClassifier
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape
    from OCP.TopAbs import TopAbs_IN, TopAbs_OUT

    faces = {lab.id: f for f, lab in zip(part.faces, part.labels, strict=True)}
    for rec in fm["faces"]:
        p, n = np.array(rec["sample_point"]), np.array(rec["normal"])
        assert np.linalg.norm(n) == pytest.approx(1.0)
        # the sample point is on its face
        v = BRepBuilderAPI_MakeVertex(occ.pnt(p)).Vertex()
        assert BRepExtrema_DistShapeShape(v, faces[rec["id"]]).Value() < 1e-6, rec["id"]
        # the normal points out: a little along it is outside, a little against it inside
        step = 1e-3
        out = BRepClass3d_SolidClassifier(part.shape, occ.pnt(p + step * n), 1e-7).State()
        inside = BRepClass3d_SolidClassifier(part.shape, occ.pnt(p - step * n), 1e-7).State()
        assert out == TopAbs_OUT and inside == TopAbs_IN, rec["id"]
    assert {f["id"] for f in fm["features"]} == {lab.feature for lab in part.labels}
    json.dumps(fm)
