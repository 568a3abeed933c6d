"""A parsed toolpath as the store keeps it (toolpath.npz beside a job's upload): the CL points,
their moves, lines and breaks, and what the reader found (reference, units, format, tools)."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from service.toolpath.model import Toolpath


def toolpath_bytes(path: Toolpath) -> bytes:
    buf = io.BytesIO()
    meta: dict[str, Any] = {
        "reference": path.reference,
        "tool_radius": path.tool_radius,
        "source_format": path.source_format,
        "source_units": path.source_units,
    }
    extra: dict[str, Any] = {}
    if path.tools is not None and path.tool is not None:
        meta["tools"] = [t.as_json() for t in path.tools]
        extra["tool"] = path.tool
    np.savez(
        buf,
        points=path.points,
        rapid=path.rapid,
        feed=path.feed,
        line=path.line,
        breaks=path.breaks,
        meta=np.array(json.dumps(meta)),
        **extra,
    )
    return buf.getvalue()


def load_toolpath(file: Path | BinaryIO) -> Toolpath:
    d = np.load(file)
    meta = json.loads(str(d["meta"]))
    if "tools" in meta:
        from service.toolpath.cutters import tool_from_json

        meta["tools"] = [tool_from_json(t) for t in meta["tools"]]
        meta["tool"] = d["tool"]
    return Toolpath(d["points"], d["rapid"], d["feed"], d["line"], d["breaks"], **meta)
