"""Reference toolpaths against the exact faces.

`zigzag` lays parallel passes along X (planes parallel to xOz, step along Y, as in the
paper's experiment), its CL points from a drop-cutter against the exact faces.
"""
from __future__ import annotations

import math

import numpy as np

from service.check import NominalPart
from service.toolpath import Toolpath


def zigzag(part: NominalPart, tool_radius: float, step_over: float, spacing: float,
           window: tuple[float, float, float, float] | None = None, offset: float = 0.0,
           reference: str = "center") -> Toolpath:
    """Zig-zag finishing path: passes along X every `step_over` in Y, CL points every
    `spacing` along X, from a drop-cutter against the exact part. `offset` lowers (< 0) or
    raises the whole path along Z. Window (x0, y0, x1, y1) defaults to the part's extent."""
    x0, y0, x1, y1 = window or (part.box[0], part.box[1], part.box[3], part.box[4])
    nx = int(math.floor((x1 - x0) / spacing + 1e-9)) + 1
    ny = int(math.floor((y1 - y0) / step_over + 1e-9)) + 1
    xs = x0 + spacing * np.arange(nx)
    ys = y0 + step_over * np.arange(ny)
    X = np.tile(xs, ny).reshape(ny, nx)
    X[1::2] = X[1::2, ::-1]  # zig-zag
    Y = np.repeat(ys, nx).reshape(ny, nx)
    Z = part.drop(X.ravel(), Y.ravel(), tool_radius).reshape(ny, nx) + offset
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    keep = np.isfinite(pts[:, 2])
    pts = pts[keep]
    n = len(pts)
    if reference == "tip":
        pts = pts - np.array([0.0, 0.0, tool_radius])
    brk = np.zeros(n, bool)
    return Toolpath(pts, np.zeros(n, bool), np.full(n, 1000.0), np.arange(1, n + 1), brk,
                    reference=reference, tool_radius=tool_radius, source_format="millcert.zigzag")
