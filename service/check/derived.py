"""The files derived from a stored report (report.json, result.npz, points.parquet): the
points CSV, the maps, the renders and the 3D view's document, each made once, on request or
after the check."""

from __future__ import annotations

import json
import os
from pathlib import Path

from service.check.maps import write_maps
from service.check.render import write_feature_renders, write_render
from service.check.statuses import STATUSES
from service.check.stored import load_result, write_points_csv, write_points_parquet
from service.check.view import view_data

DERIVED_FILES = (
    "points.csv",
    "points.parquet",
    "map.png",
    "render.png",
    "render-features.png",
    "view.json",
)  # from result.npz, report.json, points.parquet (a check's own file since the points are streamed)
ON_REQUEST = ("points.csv",)  # made when first asked for (at a fine grid, gigabytes of text)


def make_file(folder: Path, name: str, out: Path) -> None:
    """Write one of DERIVED_FILES of the report stored in `folder` to `out`: points.csv from
    points.parquet (made first from result.npz for a report stored before the points were
    streamed: its result.npz holds every point), the pictures from result.npz."""
    if name == "points.csv":
        write_points_csv(ensure_file(folder, "points.parquet"), out)
        return
    res = load_result(folder / "result.npz")
    if name == "points.parquet":
        write_points_parquet(res, out)
    elif name == "map.png":
        rep = json.loads((folder / "report.json").read_text())
        counts = [rep["summary"][s] for s in STATUSES] if "summary" in rep else None
        write_maps(res, out, f"verdict: {rep.get('verdict', '')}", counts)
    elif name == "render.png":
        write_render(res, out)
    elif name == "render-features.png":
        write_feature_renders(res, out)
    elif name == "view.json":
        verdict = json.loads((folder / "report.json").read_text()).get("verdict", "")
        out.write_text(json.dumps(view_data(res, verdict), separators=(",", ":")))
    else:
        raise KeyError(name)


def ensure_file(folder: Path, name: str) -> Path:
    """points.csv or map.png of a report folder (the command line's), made on first use."""
    target = folder / name
    if target.exists():
        return target
    tmp = folder / f".{name}.{os.getpid()}.tmp"
    make_file(folder, name, tmp)
    os.replace(tmp, target)  # atomic: a concurrent reader sees the whole file or none
    return target
