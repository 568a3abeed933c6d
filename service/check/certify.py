"""One entry point for a check, shared by the command line and the web service's workers:
read and validate (service.check.admission), run the checking means, write the report."""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cad.limits import PartLimits
from service.check.admission import parameters_of, prepare
from service.check.derived import DERIVED_FILES, ensure_file
from service.check.params import CheckRequest, PartModel
from service.check.report import summarize
from service.check.stream import StreamedCheck, stream_check
from service.geometry.customer import describe_part
from service.geometry.nominal import customer_nominal, nominal_part
from service.toolpath.model import DEFAULT_LIMITS, Limits


def certify(
    data: bytes, req: CheckRequest, out: Path, report_id: str | None = None, progress=None,
    limits: Limits = DEFAULT_LIMITS, model: CustomerModel | None = None,
) -> tuple[StreamedCheck, dict]:  # fmt: skip
    """Check a toolpath file, its points written to out/points.parquet as the tiles come; the
    check and its report. Against the test part, or the customer's `model` (customer_model)."""
    path, params = prepare(data, req, limits, model.doc if model else None)
    if isinstance(params.part, PartModel):
        part = customer_nominal(model.file, params.part.sha256, params.part.origin)  # type: ignore[union-attr]
    else:
        part = nominal_part(params.part)
    result = stream_check(path, params, Path(out) / "points.parquet", part, progress=progress)
    report = summarize(result, report_id, parameters_of(req, path, params))
    if path.warnings:
        report["warnings"] = path.warnings[:50]
    return result, report


@dataclass(frozen=True)
class CustomerModel:
    """A customer's STEP file on this machine, as a check of the command line takes it."""

    file: str
    doc: dict  # what admission needs of it (service.runtime.parts.Parts.model's fields)


def customer_model(file: str | os.PathLike, limits: PartLimits | None = None) -> CustomerModel:
    """A STEP file read and described (ParameterError or LimitError when it is no part to
    check against), for certify."""
    data = Path(file).read_bytes()
    record = describe_part(data, Path(file).name, limits)
    doc = {"id": record["id"], "name": record["name"], "sha256": hashlib.sha256(data).hexdigest(),
           "box": record["box"], "features": [f["id"] for f in record["features"]]}  # fmt: skip
    return CustomerModel(str(Path(file).resolve()), doc)


def report_bytes(result: StreamedCheck, report: dict) -> dict[str, bytes]:
    """report.json and result.npz (the maps' raster, made by the check itself), as the bytes to
    store; result.npz not when the merge wrote it to a file (result.raster_file)."""
    out = {"report.json": json.dumps(report, indent=2, default=_json_default).encode()}
    if result.raster_file is None:
        out["result.npz"] = result.raster_npz
    return out


def write_report_folder(result: StreamedCheck, report: dict, out: Path, about: dict | None = None) -> list[Path]:
    """report.json and result.npz beside the check's points.parquet in `out`, and the files
    drawn from them (points.csv, the maps, the renders, the 3D view, the certificate: `about`
    names the file and its SHA-256)."""
    out.mkdir(parents=True, exist_ok=True)
    for name, data in report_bytes(result, report).items():
        (out / name).write_bytes(data)
    if result.raster_file is not None:
        os.replace(result.raster_file, out / "result.npz")
    return [out / "report.json", out / "result.npz"] + [ensure_file(out, name, about) for name in DERIVED_FILES]


def _json_default(o):

    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o)}")
