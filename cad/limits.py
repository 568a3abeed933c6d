"""What a customer's model may be: importing it needs no OpenCascade (the API's settings take
their defaults from here)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PartLimits:
    """A model's bytes, faces and box (mm, its longest side: a part of kilometres is a unit
    misread, not a part)."""

    max_bytes: int = 64 << 20
    max_faces: int = 20_000
    max_extent_mm: float = 5_000.0
