"""Reference toolpaths on the exact faces: the paper's technique a (drop_zigzag) and
technique b (offset), their parameters and limits (params), and the kept files (files)."""

from service.toolpath.generate.drop_zigzag import drop_cutter_zigzag, zigzag
from service.toolpath.generate.files import cache_key, cached_file, generate, toolpath_file
from service.toolpath.generate.offset import offset_surfaces
from service.toolpath.generate.params import (
    TECHNIQUES,
    GenerateLimits,
    GenerateParams,
    Technique,
    ToolpathRequest,
    flat_step_over,
)

__all__ = [
    "TECHNIQUES",
    "GenerateLimits",
    "GenerateParams",
    "Technique",
    "cache_key",
    "cached_file",
    "ToolpathRequest",
    "drop_cutter_zigzag",
    "flat_step_over",
    "generate",
    "offset_surfaces",
    "toolpath_file",
    "zigzag",
]
