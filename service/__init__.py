"""The checking means, independent of the web: toolpath formats, Z-buffer, exact
projection, tolerances, reports, storage."""

__version__ = "0.1.0"
