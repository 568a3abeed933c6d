"""The test part as the service hands it out: built once per parameters, with its exports
cached (STEP, surface-model STEP, STL per tolerance, feature map, picture)."""

from __future__ import annotations

import json
import tempfile
from functools import lru_cache
from pathlib import Path

from cad import export
from cad.layout import TestPartParams
from cad.render import render
from cad.testpart import TestPart, build_surface_model, build_testpart

__all__ = [
    "part",
    "surface_model",
    "step",
    "surfaces_step",
    "stl",
    "feature_map",
    "picture",
    "export_bundle",
]


def part(tool_radius: float = 5.0) -> TestPart:
    return build_testpart(TestPartParams(float(tool_radius)))


def surface_model(tool_radius: float = 5.0) -> TestPart:
    return build_surface_model(TestPartParams(float(tool_radius)))


@lru_cache(maxsize=16)
def step(tool_radius: float = 5.0) -> bytes:
    return export.step_bytes(part(tool_radius))


@lru_cache(maxsize=16)
def surfaces_step(tool_radius: float = 5.0) -> bytes:
    return export.step_bytes(surface_model(tool_radius))


@lru_cache(maxsize=32)
def stl(tool_radius: float = 5.0, tolerance: float = 0.01, angle_deg: float = 5.0) -> bytes:
    return export.stl_bytes(export.mesh(part(tool_radius), tolerance, angle_deg))


@lru_cache(maxsize=16)
def feature_map(tool_radius: float = 5.0) -> dict:
    return export.feature_map(part(tool_radius))


@lru_cache(maxsize=8)
def picture(tool_radius: float = 5.0) -> bytes:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "part.png"
        render(part(tool_radius), p)
        return p.read_bytes()


def export_bundle(out: Path, tool_radius: float = 5.0, tolerance: float = 0.01, angle_deg: float = 5.0) -> list[Path]:
    """Write model.step, surfaces.step, model.stl, features.json and part.png into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    files = {
        "model.step": step(tool_radius),
        "surfaces.step": surfaces_step(tool_radius),
        "model.stl": stl(tool_radius, tolerance, angle_deg),
        "features.json": json.dumps(feature_map(tool_radius), indent=2).encode(),
        "part.png": picture(tool_radius),
    }
    written = []
    for name, data in files.items():
        (out / name).write_bytes(data)
        written.append(out / name)
    return written
