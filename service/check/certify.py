"""One entry point for a check, shared by the command line and the web service: validate the
request, read the toolpath strictly, run the checking means, write the report."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from cad.testpart import TestPartParams
from service.check.params import CheckParams, CheckRequest
from service.check.report import ensure_file, save_result, summarize
from service.check.run import CheckResult, run_check
from service.errors import ParameterError
from service.geometry.nominal import nominal_part
from service.toolpath.formats import read_toolpath
from service.toolpath.model import DEFAULT_LIMITS, Limits, Toolpath


def prepare(data: bytes, req: CheckRequest, limits: Limits = DEFAULT_LIMITS) -> tuple[Toolpath, CheckParams]:
    """Read and validate (the request's own bounds were checked when it was made): raises
    ParseError, ParameterError, LimitError, GeometryError."""
    band = req.band()
    path = read_toolpath(
        data,
        format=req.format,
        units=req.units,
        reference=req.reference,
        tool_radius=req.tool_radius,
        chord_tolerance=req.chord_tolerance,
        limits=limits,
        dialect=req.dialect,
    )
    radius = req.tool_radius if req.tool_radius is not None else path.tool_radius
    if radius is None:
        raise ParameterError("tool_radius", "required: the file does not give its tool (no CUTTER/TLDATA record)")
    try:
        part_params = TestPartParams(req.part_tool_radius if req.part_tool_radius is not None else radius)
    except ValueError as exc:
        raise ParameterError(
            "part_tool_radius", f"{exc} (give part_tool_radius to check against another part)"
        ) from None
    return path, CheckParams(tool_radius=float(radius), grid_step=float(req.grid_step), band=band, part=part_params)


def parameters_of(req: CheckRequest, path: Toolpath, params: CheckParams) -> dict:
    return {
        **{k: v for k, v in asdict(req).items()},
        "format": path.source_format,
        "units": path.source_units,
        "reference": path.reference,
        "dialect": path.dialect,
        "program": path.program,
        "tool_radius": params.tool_radius,
        "grid_step": params.grid_step,
        "band": {"lower": params.band.lower, "upper": params.band.upper, "source": params.band.source},
        "part": {"tool_radius": params.part.tool_radius},
        "stock_allowance": params.stock_allowance,
    }


def certify(
    data: bytes, req: CheckRequest, report_id: str | None = None, progress=None, limits: Limits = DEFAULT_LIMITS
) -> tuple[CheckResult, dict]:
    path, params = prepare(data, req, limits)
    part = nominal_part(params.part)
    result = run_check(path, params, part, progress=progress)
    report = summarize(result, report_id, parameters_of(req, path, params))
    if path.warnings:
        report["warnings"] = path.warnings[:50]
    return result, report


def write_report_folder(result: CheckResult, report: dict, out: Path, files: bool = True) -> list[Path]:
    """report.json and result.npz in `out`; with `files`, points.csv and map.png too (else
    they are made from result.npz on first request: see service.check.report.ensure_file)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(report, indent=2, default=_json_default))
    save_result(result, out / "result.npz")
    written = [out / "report.json", out / "result.npz"]
    if files:
        written += [ensure_file(out, "points.csv"), ensure_file(out, "map.png")]
    return written


def _json_default(o):

    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o)}")
