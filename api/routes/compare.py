"""Two reports compared (post v1 against v2): made once by a worker from both reports' points
(service.check.compare), kept under comparisons/ by their ids and the threshold, answered as
JSON and as a difference map; the page is in pages.py."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi.responses import FileResponse
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from api.auth import Caller, Reader
from api.deps import PoolDep, SettingsDep, StoreDep
from api.routes.reports import ReportId
from api.schemas import PROBLEM, CompareOut
from api.settings import Settings
from api.tasks import key_of, made_by_worker
from api.views import record
from service.errors import ParameterError
from service.runtime.jobs import Task, WorkerPool
from service.runtime.storage import Store

router = APIRouter(prefix="/v1/reports", tags=["reports"])
Threshold = Annotated[
    float,
    Query(gt=0, le=10, description="|Δe| (mm) over which a point counts as changed (a status change always does)"),
]


async def comparison(
    store: Store, pool: WorkerPool, settings: Settings, caller: Caller, a: str, b: str, threshold: float
) -> Path:
    """The folder of report b's comparison against report a (compare.json, map.png), made by a
    worker when it is not kept yet: 404 for a report the caller cannot see or that has no
    points (not done), 422 for two reports that share no grid."""
    recs = [await run_in_threadpool(record, store, rid, caller.sees) for rid in (a, b)]
    for rec in recs:
        if rec.status != "done":
            raise StarletteHTTPException(404, f"report {rec.id} is {rec.status}: it has no points to compare")
    if a == b:
        raise ParameterError("b", "a report compared with itself: give another report's id")
    key = key_of({"compare": [a, b], "threshold": threshold})
    folder = settings.data_dir / "comparisons" / key
    if not await run_in_threadpool((folder / "compare.json").exists):
        task = Task("compare", key, caller.tenant, {"a": a, "b": b, "threshold": threshold})
        await made_by_worker(pool, settings, task, "comparison")
    return folder


def links(a: str, b: str, threshold: float) -> dict[str, str]:
    q = f"?threshold={threshold:g}"
    return {"self": f"/v1/reports/{a}/compare/{b}{q}", "map": f"/v1/reports/{a}/compare/{b}/map.png{q}",
            "page": f"/reports/{a}/compare/{b}{q}", "a": f"/v1/reports/{a}", "b": f"/v1/reports/{b}"}  # fmt: skip


async def compared(
    store: Store, pool: WorkerPool, settings: Settings, caller: Caller, a: str, b: str, threshold: float
) -> dict[str, Any]:
    folder = await comparison(store, pool, settings, caller, a, b, threshold)
    doc: dict[str, Any] = json.loads(await run_in_threadpool((folder / "compare.json").read_bytes))
    return doc | {"links": links(a, b, threshold)}


@router.get(
    "/{report_id}/compare/{other_id}",
    summary="Compare another report with this one, point by point",
    description="Report `other_id` (b) against `report_id` (a): both verdicts per feature and face, the points "
    "whose status changed or whose deviation moved by more than `threshold`, the largest changes with the "
    "toolpath lines on either side. Both must be done, of the same part at the same grid step (their regions "
    "may differ: the points both have are compared).",
    response_model=CompareOut,
    responses={404: PROBLEM, 410: PROBLEM, 422: PROBLEM, 503: PROBLEM},
)
async def compare_reports(
    store: StoreDep,
    pool: PoolDep,
    settings: SettingsDep,
    caller: Reader,
    report_id: ReportId,
    other_id: ReportId,
    threshold: Threshold = 0.001,
) -> dict[str, Any]:
    return await compared(store, pool, settings, caller, report_id, other_id, threshold)


@router.get(
    "/{report_id}/compare/{other_id}/map.png",
    summary="The difference map of two reports: Δe and the status changes",
    response_class=FileResponse,
    responses={200: {"content": {"image/png": {}}}, 404: PROBLEM, 422: PROBLEM},
)
async def compare_map(
    store: StoreDep,
    pool: PoolDep,
    settings: SettingsDep,
    caller: Reader,
    report_id: ReportId,
    other_id: ReportId,
    threshold: Threshold = 0.001,
) -> FileResponse:
    folder = await comparison(store, pool, settings, caller, report_id, other_id, threshold)
    return FileResponse(folder / "map.png", media_type="image/png")
