"""Toolpath formats: readers (strict) and writers for G-code, APT CLDATA, JSON and CSV CL
points, and format detection. `read_toolpath` is the one entry point."""
from __future__ import annotations

from service.formats.detect import FORMATS, detect_format, read_toolpath

__all__ = ["FORMATS", "detect_format", "read_toolpath"]
