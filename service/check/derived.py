"""The files derived from a stored report (report.json, result.npz, points.parquet): the
points CSV, the maps, the renders, the 3D view's document and the certificate, each made once,
on request or after the check."""

from __future__ import annotations

import json
import os
from pathlib import Path

from service.check.certificate import write_certificate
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
    "certificate.pdf",
)  # from result.npz, report.json, points.parquet (a check's own file since the points are streamed)
# made when first asked for: points.csv (at a fine grid, gigabytes of text), the certificate
# (a second of drawing that most reports are never filed with)
ON_REQUEST = ("points.csv", "certificate.pdf")


def make_file(folder: Path, name: str, out: Path, about: dict | None = None) -> None:
    """Write one of DERIVED_FILES of the report stored in `folder` to `out`: points.csv from
    points.parquet (made first from result.npz for a report stored before the points were
    streamed: its result.npz holds every point), the pictures from result.npz, the
    certificate from report.json and map.png with `about` the report's record (its id, file
    name, the upload's SHA-256, when it was made)."""
    if name == "points.csv":
        write_points_csv(ensure_file(folder, "points.parquet"), out)
        return
    if name == "certificate.pdf":
        rep = json.loads((folder / "report.json").read_text())
        write_certificate(rep, about or {}, ensure_file(folder, "map.png"), out)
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


def ensure_file(folder: Path, name: str, about: dict | None = None) -> Path:
    """A derived file of a report folder (the command line's), made on first use."""
    target = folder / name
    if target.exists():
        return target
    tmp = folder / f".{name}.{os.getpid()}.tmp"
    make_file(folder, name, tmp, about)
    os.replace(tmp, target)  # atomic: a concurrent reader sees the whole file or none
    return target
