"""Reference toolpath files: generated once per parameters and kept in a folder under a hash
of them (generation is deterministic: the same parameters give the same file)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from cad.layout import TestPartParams
from service import __version__
from service.toolpath.formats import registry
from service.toolpath.generate.params import GenerateLimits, GenerateParams
from service.toolpath.model import Toolpath

if TYPE_CHECKING:
    from service.geometry.nominal import NominalPart

CACHE_FILES = 200  # toolpath files kept by toolpath_file
_GENERATING = threading.Lock()  # numba's parallel kernels are not to be entered from two threads at once


def generate(
    part: NominalPart, params: GenerateParams, limits: GenerateLimits = GenerateLimits(), progress=None
) -> Toolpath:
    """The reference toolpath of params.technique on the part; `progress(fraction, stage)`."""
    # the generators need the exact faces' kernels: imported where a part is, never by the API
    from service.toolpath.generate.drop_zigzag import drop_cutter_zigzag
    from service.toolpath.generate.offset import offset_surfaces

    if params.technique == "a":
        return drop_cutter_zigzag(part, params, limits, progress)
    return offset_surfaces(part, params, limits, progress)


def cache_key(
    params: GenerateParams, fmt: str, part_tool_radius: float | None = None, model: dict | None = None
) -> str:
    """The name of the kept file of these parameters (the same parameters, the same file), on
    the test part or on a customer's `model` (its STEP file's SHA-256)."""
    part_r = float(part_tool_radius or params.tool_radius)
    doc = {"v": __version__, "params": dataclasses.asdict(params), "format": fmt, "part": part_r}
    if model is not None:
        doc["part"] = model["sha256"]
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:24]


def cached_file(cache_dir: Path, key: str, fmt: str) -> tuple[bytes, int] | None:
    """(file bytes, CL points) of a kept file, or None."""
    cached = cache_dir / f"{key}.{registry.get(fmt).extension}"
    try:
        return cached.read_bytes(), int(cached.with_suffix(".n").read_text())
    except (FileNotFoundError, ValueError):
        return None


def toolpath_file(
    params: GenerateParams,
    fmt: str,
    part_tool_radius: float | None = None,
    cache_dir: Path | None = None,
    limits: GenerateLimits = GenerateLimits(),
    progress=None,
    model: dict | None = None,
) -> tuple[bytes, int]:
    """(file bytes, CL points) of a reference toolpath on the test part of radius
    part_tool_radius (default the tool's), or on a customer's `model` ({file, sha256}: its STEP
    file), kept in cache_dir by a hash of its parameters."""
    writer = registry.get(fmt)
    part_r = float(part_tool_radius or params.tool_radius)
    key = cache_key(params, fmt, part_r, model)
    if cache_dir and (hit := cached_file(cache_dir, key, fmt)):
        return hit
    # the part is built in a worker, never by the API
    from service.geometry.nominal import customer_nominal, nominal_part

    part = customer_nominal(model["file"], model["sha256"]) if model else nominal_part(TestPartParams(part_r))
    with _GENERATING:
        path = generate(part, params, limits, progress)
    data = writer.write(path).encode()
    if cache_dir:
        cached = cache_dir / f"{key}.{writer.extension}"
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_suffix(".tmp")
        tmp.write_bytes(data)
        cached.with_suffix(".n").write_text(str(len(path)))  # first: a file is kept with its count
        tmp.replace(cached)
        kept = sorted(cache_dir.glob("*.n"), key=lambda f: f.stat().st_mtime)
        for old in kept[:-CACHE_FILES]:
            for f in cache_dir.glob(old.stem + ".*"):
                f.unlink(missing_ok=True)
    return data, len(path)
