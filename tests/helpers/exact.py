"""Independent answers to check the checking means against: the lowest point of a ball swept
along a polyline by brute force, and OpenCascade's own signed distance to a solid."""

from __future__ import annotations

import numpy as np
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
from OCP.BRepClass3d import BRepClass3d_SolidClassifier
from OCP.BRepExtrema import BRepExtrema_DistShapeShape
from OCP.TopAbs import TopAbs_IN, TopAbs_SHELL
from OCP.TopExp import TopExp_Explorer

from cad import occ


def swept_ball_low(x: float, y: float, centres: np.ndarray, R: float, step: float = 0.002) -> float:
    """The lowest point of the ball swept along the polyline of its centres on the vertical line
    (x, y), by brute force: each segment cut into pieces of at most `step` mm, every ball there
    (off by at most step² / 8R ≈ 2e-7 mm below the true envelope)."""
    a_all, b_all = centres[:-1], centres[1:]
    ab = b_all[:, :2] - a_all[:, :2]
    t = np.clip(np.einsum("ij,ij->i", [x, y] - a_all[:, :2], ab) / np.maximum((ab * ab).sum(axis=1), 1e-300), 0, 1)
    foot = a_all[:, :2] + t[:, None] * ab
    near = np.nonzero(np.hypot(foot[:, 0] - x, foot[:, 1] - y) <= R)[0]  # the segments passing within reach
    best = np.inf
    for k in near:
        a, b = centres[k], centres[k + 1]
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        c = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        d2 = (c[:, 0] - x) ** 2 + (c[:, 1] - y) ** 2
        ok = d2 <= R * R
        if ok.any():
            best = min(best, float((c[ok, 2] - np.sqrt(R * R - d2[ok])).min()))
    return best


def occ_signed_distance(shape, p) -> float:
    """OpenCascade's distance from p to the solid's boundary (its shell: to the solid itself
    a point inside is at 0), negative inside it."""
    v = BRepBuilderAPI_MakeVertex(occ.pnt(p)).Vertex()
    shell = TopExp_Explorer(shape, TopAbs_SHELL).Current()
    d = BRepExtrema_DistShapeShape(v, shell).Value()
    inside = BRepClass3d_SolidClassifier(shape, occ.pnt(p), 1e-9).State() == TopAbs_IN
    return -d if inside else d
