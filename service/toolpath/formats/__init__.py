"""Toolpath formats: readers (strict) and writers for G-code, APT CLDATA, JSON and CSV CL
points, and format detection. `read_toolpath` is the one entry point."""

from __future__ import annotations

from service.toolpath.formats.detect import detect_format, read_toolpath
from service.toolpath.formats.registry import FORMATS, NAMES, FormatName, get, write

__all__ = ["FORMATS", "NAMES", "FormatName", "detect_format", "get", "read_toolpath", "write"]
