"""Reports: check a toolpath (201 with the report for a small job, 202 and a job to follow for
a large one), list them, read one, its files, and its progress as server-sent events."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, StreamingResponse
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from api import problems
from api.deps import AllLimits, LimitsDep, PoolDep, SettingsDep, StoreDep
from api.pages import report_page
from api.schemas import PROBLEM, CheckQuery, JobOut, ReportList, ReportOut
from api.settings import Settings
from api.uploads import read_body, read_form
from api.views import full_report, job_json, record
from cad.testpart import FOOTPRINT
from service.check.certify import parameters_of, prepare
from service.check.params import CheckRequest
from service.check.report import ensure_file
from service.errors import LimitError
from service.geometry.grid import grid_axes
from service.runtime.jobs import WorkerPool, params_to_json
from service.runtime.storage import JobRecord, Store
from service.toolpath.model import Toolpath

router = APIRouter(prefix="/v1/reports", tags=["reports"])
REPORT_ID = PathParam(pattern="^[0-9a-f]{32}$", description="report id")
ReportId = Annotated[str, REPORT_ID]


def _prepare(
    data: bytes, req: CheckRequest, settings: Settings, limits: AllLimits
) -> tuple[Toolpath, dict[str, Any], bool]:
    path, params = prepare(data, req, limits.toolpath)
    # the grid size is known before the part is built: its footprint is the block's
    x0, y0, x1, y1 = FOOTPRINT
    xs, ys = grid_axes((x0, y0, 0.0, x1, y1, 0.0), params.grid_step)
    n_grid = len(xs) * len(ys)
    if n_grid > limits.check.max_grid_points:
        raise LimitError(
            "max_grid_points",
            f"grid_step {params.grid_step} mm gives {n_grid:,} grid points, over the "
            f"limit of {limits.check.max_grid_points:,}",
        )
    if len(path) - 1 > limits.check.max_segments:
        raise LimitError("max_segments", "too many toolpath segments")
    request_doc = {
        "check": params_to_json(params),
        "parameters": parameters_of(req, path, params),
        "warnings": path.warnings[:50],
    }
    small = n_grid <= settings.sync_max_grid_points and len(path) <= settings.sync_max_toolpath_points
    return path, request_doc, small


def validated_query(fields: dict) -> CheckRequest:
    """Form fields as a check request; an invalid one is the same 422 as an invalid query."""
    try:
        q = CheckQuery.model_validate({k: v for k, v in fields.items() if v not in ("", None)})
    except ValidationError as exc:
        raise RequestValidationError(exc.errors()) from None
    return CheckRequest(**q.model_dump())


async def submit(
    store: Store, pool: WorkerPool, data: bytes, filename: str, req: CheckRequest, settings: Settings, limits: AllLimits
) -> JobRecord | JSONResponse:
    """The stored job (done already when it was small), or a 503 answer when the queue is full."""
    if not pool.has_room():
        return problems.problem(503, "Busy", "the job queue is full; try again shortly", headers={"Retry-After": "5"})
    path, request_doc, small = await run_in_threadpool(_prepare, data, req, settings, limits)
    rid = await run_in_threadpool(store.create, request_doc, filename, data, path)
    done = pool.submit(rid)
    if small:
        await run_in_threadpool(done.wait, settings.sync_timeout_s)
    return record(store, rid)


@router.post(
    "",
    status_code=201,
    summary="Check a toolpath against the test part",
    description="The body is the toolpath file itself (G-code, APT CLDATA, JSON or CSV CL points), or a "
    "multipart form with a `file` part and the parameters as fields. Small jobs answer 201 with "
    "the report; large ones 202 with a job whose `Location` can be followed (polling, or the "
    "server-sent events at `/v1/reports/{id}/events`).",
    responses={
        201: {"model": ReportOut, "description": "the report"},
        202: {"model": JobOut, "description": "accepted: follow Location"},
        413: PROBLEM,
        415: PROBLEM,
        422: PROBLEM,
        503: PROBLEM,
    },
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {
                "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
                "text/plain": {"schema": {"type": "string"}},
                "multipart/form-data": {
                    "schema": {
                        "type": "object",
                        "required": ["file"],
                        "properties": {"file": {"type": "string", "format": "binary"}},
                    }
                },
            },
        }
    },
)
async def create_report(
    request: Request,
    q: Annotated[CheckQuery, Query()],
    settings: SettingsDep,
    limits: LimitsDep,
    store: StoreDep,
    pool: PoolDep,
) -> JSONResponse:
    req = CheckRequest(**q.model_dump())
    if request.headers.get("content-type", "").startswith("multipart/form-data"):
        data, filename, fields = await read_form(request, settings.max_upload_bytes)
        if fields:
            req = validated_query({**q.model_dump(exclude_none=True), **fields})
    else:
        data, filename = await read_body(request, settings.max_upload_bytes), ""
    rec = await submit(store, pool, data, filename, req, settings, limits)
    if isinstance(rec, JSONResponse):
        return rec
    headers = {"Location": f"/v1/reports/{rec.id}"}
    if rec.status == "done":
        return JSONResponse(full_report(store, rec), status_code=201, headers=headers)
    return JSONResponse(job_json(rec), status_code=202, headers=headers)


@router.get("", summary="Earlier reports, newest first", response_model=ReportList)
def list_reports(
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=10_000_000)] = 0,
) -> dict[str, Any]:
    recs, total = store.list(limit, offset)
    return {"total": total, "items": [job_json(r) for r in recs]}


@router.get(
    "/{report_id}",
    summary="A report, or its job while it runs",
    responses={200: {"model": ReportOut, "description": "the report, or its job (JobOut) while it runs"}, 404: PROBLEM},
)
def get_report(store: StoreDep, report_id: ReportId) -> JSONResponse:
    rec = record(store, report_id)
    if rec.status == "done":
        return JSONResponse(full_report(store, rec))
    return JSONResponse(job_json(rec))


async def _result_file(store: Store, report_id: str, name: str) -> Path:
    rec = record(store, report_id)
    if rec.status != "done":
        raise StarletteHTTPException(404, f"report {report_id} is {rec.status}: it has no {name} yet")
    return await run_in_threadpool(ensure_file, store.folder(report_id), name)


@router.get(
    "/{report_id}/points.csv",
    summary="Every grid point of the report",
    response_class=FileResponse,
    responses={200: {"content": {"text/csv": {}}}, 404: PROBLEM},
)
async def points_csv(store: StoreDep, report_id: ReportId) -> FileResponse:
    return FileResponse(
        await _result_file(store, report_id, "points.csv"),
        media_type="text/csv",
        filename=f"millcert-{report_id}-points.csv",
    )


@router.get(
    "/{report_id}/map.png",
    summary="Status and deviation maps",
    response_class=FileResponse,
    responses={200: {"content": {"image/png": {}}}, 404: PROBLEM},
)
async def map_png(store: StoreDep, report_id: ReportId) -> FileResponse:
    return FileResponse(await _result_file(store, report_id, "map.png"), media_type="image/png")


@router.get(
    "/{report_id}/report.html", summary="The report as a page", response_class=HTMLResponse, responses={404: PROBLEM}
)
def report_html(request: Request, store: StoreDep, report_id: ReportId) -> HTMLResponse:
    return report_page(request, store, report_id)


@router.get(
    "/{report_id}/events",
    summary="Progress as server-sent events until the job ends",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/event-stream": {}}}, 404: PROBLEM},
)
async def events(request: Request, store: StoreDep, report_id: ReportId) -> StreamingResponse:
    record(store, report_id)

    async def stream() -> AsyncIterator[str]:
        last = None
        while True:
            rec = await run_in_threadpool(store.get, report_id)
            if rec is None:  # deleted while followed
                return
            state = (rec.status, rec.progress, rec.stage)
            if state != last:
                last = state
                yield f"event: progress\ndata: {json.dumps(job_json(rec))}\n\n"
            if rec.status in ("done", "failed"):
                yield f"event: {rec.status}\ndata: {json.dumps(job_json(rec))}\n\n"
                return
            if await request.is_disconnected():
                return
            await asyncio.sleep(0.25)

    return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})
