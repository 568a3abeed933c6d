"""Reports: check a toolpath (202 and a job to follow; 201 with the report for a small job whose
client sends `Prefer: wait=N`), list them, read one, its files (JUnit XML among them), and its
progress as server-sent events."""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
import dataclasses
import json
import shutil
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response, StreamingResponse
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from api.auth import Caller, Reader, Submission, Submitter
from api.deps import AllLimits, LimitsDep, PoolDep, ReadersDep, SettingsDep, StoreDep
from api.prefer import PreferHeader, wait_of
from api.rendering import report_page
from api.routes.parts import model_of
from api.schemas import PROBLEM, CheckQuery, JobOut, ReportList, ReportOut
from api.settings import Settings
from api.uploads import body_filename, body_to_file, form_to_file
from api.views import full_report, job_json, record
from service.check.cost import files_estimate
from service.check.junit import Entry, junit_xml
from service.check.params import CheckRequest
from service.errors import BusyError, StorageError
from service.runtime.database import fault
from service.runtime.jobs import Task, WorkerPool
from service.runtime.readers import ReaderPool, ReadTask
from service.runtime.schema import ACTIVE
from service.runtime.storage import Admission, JobRecord, Store

FILE_WAIT_S = 120.0  # a derived file is waited for this long, then 503 Retry-After
HEARTBEAT_S = 15.0  # a followed job quiet this long gets a comment line

router = APIRouter(prefix="/v1/reports", tags=["reports"])
REPORT_ID = PathParam(pattern="^[0-9a-f]{32}$", description="report id")
ReportId = Annotated[str, REPORT_ID]


def validated_query(fields: dict) -> CheckRequest:
    """Form fields as a check request; an invalid one is the same 422 as an invalid query."""
    try:
        q = CheckQuery.model_validate({k: v for k, v in fields.items() if v not in ("", None)})
    except ValidationError as exc:
        raise RequestValidationError(exc.errors()) from None
    return CheckRequest(**q.model_dump())


async def finished(fut: cf.Future[dict | None], timeout: float) -> bool:
    """Wait for a task without holding a thread; False when the time ran out."""
    try:
        await asyncio.wait_for(asyncio.shield(asyncio.wrap_future(fut)), timeout)
        return True
    except TimeoutError:
        return False


# what an upload may answer besides its success
UPLOAD_PROBLEMS: dict[int | str, dict[str, Any]] = {code: PROBLEM for code in (401, 403, 413, 415, 422, 429, 503, 507)}


async def model_for(store: Store, req: CheckRequest, caller: Caller) -> dict | None:
    """What a check needs of the customer's part its request names (None: the test part); a
    404 when the caller has no such part."""
    return await model_of(store, req.part, caller.sees)


async def admit(store: Store, pool: WorkerPool, settings: Settings, caller: Caller, size: int) -> None:
    """Room for `size` bytes of uploads: the store writable, the tenant's quota not used up
    (StorageError otherwise)."""
    if pool.storage_error is not None:
        raise pool.storage_error
    if settings.tenant_quota_bytes:
        used, _ = await run_in_threadpool(store.usage, caller.tenant)
        if used + size > settings.tenant_quota_bytes:
            raise StorageError(
                "full", f"your storage quota of {settings.tenant_quota_bytes:,} bytes is used: delete reports"
            )


async def staged_upload(
    request: Request, store: Store, pool: WorkerPool, settings: Settings
) -> tuple[Path, str, dict[str, str]]:
    """The request's upload streamed into a new staged folder (upload.bin): the raw body, or the
    `file` part of a multipart form; (the folder, the file's name, the form's other fields). A
    store that cannot be written is said before a byte is read (StorageError)."""
    if pool.storage_error is not None:
        raise pool.storage_error
    folder = await run_in_threadpool(store.stage)
    try:
        if request.headers.get("content-type", "").startswith("multipart/form-data"):
            filename, fields, _ = await form_to_file(request, folder / "upload.bin", settings.max_upload_bytes)
            return folder, filename, fields
        await body_to_file(request, folder / "upload.bin", settings.max_upload_bytes)
        return folder, body_filename(request), {}
    except BaseException as exc:
        await run_in_threadpool(shutil.rmtree, folder, True)
        if isinstance(exc, OSError):
            raise fault(exc, store.root) from exc
        raise


def read_task(
    kind: str, folder: Path, req: CheckRequest, limits: AllLimits, settings: Settings, model: dict | None = None
) -> ReadTask:
    """What a reader process is to read in a staged folder, with the service's limits, against
    the customer's part `model` (model_for) or the test part."""
    archive = {
        "max_files": settings.max_batch_files,
        "max_bytes": settings.max_batch_bytes,
        "max_file_bytes": settings.max_upload_bytes,
    }
    doc = {"toolpath": dataclasses.asdict(limits.toolpath), "check": dataclasses.asdict(limits.check)}
    return ReadTask(kind, str(folder), dataclasses.asdict(req), doc, archive, model)


async def read_staged(readers: ReaderPool, task: ReadTask) -> dict[str, Any]:
    """The read of a staged upload by a reader process: its result, or the error that refuses
    the file (raised here)."""
    return await asyncio.wrap_future(readers.submit(task))


def admission(read: dict[str, Any], settings: Settings) -> Admission:
    """What a read job is admitted under: the bytes its report will write, reserved of its
    tenant's quota, and the tenant's share of the queue (Store.create_staged checks both)."""
    return Admission(files_estimate(read["grid_points"]), settings.tenant_quota_bytes, settings.tenant_jobs)


def is_small(read: dict[str, Any], settings: Settings) -> bool:
    """A job answered with its report at once (201), not followed (202)."""
    return bool(
        read["grid_points"] <= settings.sync_max_grid_points and read["points"] <= settings.sync_max_toolpath_points
    )


async def submit(
    store: Store,
    pool: WorkerPool,
    readers: ReaderPool,
    staged: tuple[Path, str],
    req: CheckRequest,
    settings: Settings,
    limits: AllLimits,
    caller: Caller,
    wait_s: float = 0.0,
) -> JobRecord:
    """The stored job of a staged upload (folder, file name): read by a reader process, then
    made a job whole (and waited for up to `wait_s` when it is small). Raises BusyError when there is no room
    (the queue's slot is taken before any reading), StorageError when the store is full, and the
    reader's refusal of the file. The stage is gone after, whatever happened."""
    folder, filename = staged
    try:
        model = await model_for(store, req, caller)
        await admit(store, pool, settings, caller, (folder / "upload.bin").stat().st_size)
        slot = pool.reserve(caller.tenant)
        try:
            read = await read_staged(readers, read_task("toolpath", folder, req, limits, settings, model))
            rid = await run_in_threadpool(
                store.create_staged, read["request"], filename, folder, caller.tenant, pool.instance,
                admission(read, settings),
            )  # fmt: skip
        except BaseException:
            pool.release(slot)
            raise
    finally:
        await run_in_threadpool(shutil.rmtree, folder, True)  # (renamed away when it became a job)
    fut = pool.submit(Task("check", rid, caller.tenant), slot)
    if wait_s > 0 and is_small(read, settings):
        await finished(fut, wait_s)
    return await run_in_threadpool(record, store, rid, caller.sees)


@router.post(
    "",
    status_code=201,
    summary="Check a toolpath against the test part, or a part of yours (part=<id>)",
    description="The body is the toolpath file itself (G-code, APT CLDATA, JSON or CSV CL points), or a "
    "multipart form with a `file` part and the parameters as fields. It answers at once, 202 with "
    "the job: follow its `Location` (polling, or the server-sent events at `/v1/reports/{id}/events`). "
    "With `Prefer: wait=N` (RFC 7240) a small job is waited for up to N seconds and answered 201 "
    "with the report.",
    responses={
        201: {"model": ReportOut, "description": "the report"},
        202: {"model": JobOut, "description": "accepted: follow Location"},
        **UPLOAD_PROBLEMS,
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
    readers: ReadersDep,
    caller: Submission,
    prefer: PreferHeader = None,
) -> JSONResponse:
    req = CheckRequest(**q.model_dump())
    folder, filename, fields = await staged_upload(request, store, pool, settings)
    try:
        if fields:
            req = validated_query({**q.model_dump(exclude_none=True), **fields})
    except BaseException:
        await run_in_threadpool(shutil.rmtree, folder, True)
        raise
    wait = wait_of(prefer, settings)
    rec = await submit(store, pool, readers, (folder, filename), req, settings, limits, caller, wait.seconds)
    headers = {"Location": f"/v1/reports/{rec.id}", **wait.headers()}
    if rec.status == "done":
        return JSONResponse(await run_in_threadpool(full_report, store, rec), status_code=201, headers=headers)
    return JSONResponse(job_json(rec), status_code=202, headers=headers)


@router.get("", summary="Earlier reports, newest first", response_model=ReportList)
def list_reports(
    store: StoreDep,
    caller: Reader,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=10_000_000)] = 0,
) -> dict[str, Any]:
    recs, total = store.list(limit, offset, caller.sees)
    return {"total": total, "items": [job_json(r) for r in recs]}


@router.get(
    "/{report_id}",
    summary="A report, or its job while it runs",
    responses={
        200: {"model": ReportOut, "description": "the report, or its job (JobOut) while it runs"},
        404: PROBLEM,
        410: PROBLEM,
    },
)
def get_report(store: StoreDep, caller: Reader, report_id: ReportId) -> JSONResponse:
    rec = record(store, report_id, caller.sees)
    if rec.status == "done":
        return JSONResponse(full_report(store, rec))
    return JSONResponse(job_json(rec))


@router.delete(
    "/{report_id}",
    status_code=204,
    summary="Delete a report (a queued or running job is cancelled first)",
    responses={204: {"description": "deleted"}, 404: PROBLEM},
)
def delete_report(store: StoreDep, pool: PoolDep, caller: Submitter, report_id: ReportId) -> Response:
    rec = record(store, report_id, caller.sees)
    if rec.status in ("queued", "running"):
        pool.cancel(report_id)
    store.delete(report_id)
    return Response(status_code=204)


@router.post(
    "/{report_id}/cancel",
    summary="Cancel a queued or running job",
    response_model=JobOut,
    responses={404: PROBLEM, 409: PROBLEM},
)
def cancel_report(store: StoreDep, pool: PoolDep, caller: Submitter, report_id: ReportId) -> dict[str, Any]:
    rec = record(store, report_id, caller.sees)
    if not pool.cancel(report_id):
        raise StarletteHTTPException(409, f"report {report_id} has ended ({rec.status}): nothing to cancel")
    return job_json(record(store, report_id, caller.sees))


async def _result_file(store: Store, pool: WorkerPool, caller: Caller, report_id: str, name: str) -> Path:
    """A derived file of a done report, made by a worker (once: a second asker waits for the
    same task) and checked against its checksum. Asked the moment its report is done, it is
    waited for while the check's own task ends (it makes the eager files) and then made (a
    file made on request); never a 404 for a file a done report has. A store that cannot be
    written: 503 (or 507 when full)."""
    rec = await run_in_threadpool(record, store, report_id, caller.sees)
    if rec.status != "done":
        raise StarletteHTTPException(404, f"report {report_id} is {rec.status}: it has no {name} yet")
    for _ in range(2):  # the check's own task, then (if it did not make this one) a files task
        if name in (rec.files or {}):
            break
        if pool.storage_error is not None:
            raise pool.storage_error
        fut = pool.active(report_id) or pool.submit(Task("files", report_id, rec.tenant))
        if not await finished(fut, FILE_WAIT_S):
            raise BusyError("queue", f"the {name} of this report is being made", retry_after=5)
        error = fut.result()
        if error is not None and error.get("status") in (503, 507):
            raise StorageError("full" if error["status"] == 507 else "read-only", str(error.get("detail", "")))
        rec = await run_in_threadpool(record, store, report_id, caller.sees)
    if name not in (rec.files or {}):
        raise StarletteHTTPException(404, f"report {report_id} is {rec.status}: it has no {name}")
    return await run_in_threadpool(store.verified, rec, name)


# the files a worker derives from a report (service.check.derived.DERIVED_FILES): one route each
DERIVED = {
    "points.csv": ("text/csv", "Every grid point of the report"),
    "points.parquet": (
        "application/vnd.apache.parquet",
        "Every grid point of the report in Parquet, at full precision (face, feature, status dictionary-encoded)",
    ),
    "map.png": ("image/png", "Status and deviation maps"),
    "render.png": ("image/png", "The simulated surface, shaded as a photograph of the milled part would show it"),
    "render-features.png": ("image/png", "The simulated surface of every feature, zoomed and shaded"),
    "view.json": (
        "application/json",
        "What the 3D viewer draws: the part's top as a lattice of grid points with e, status, face, line",
    ),
    "certificate.pdf": (
        "application/pdf",
        "A printable certificate: verdict, file and part with their SHA-256, tools, band, coverage, per-feature "
        "table, maps, worst points, warnings, report id, date and version",
    ),
}


def _derived_route(name: str, media: str):  # type: ignore[no-untyped-def]
    async def derived(store: StoreDep, pool: PoolDep, caller: Reader, report_id: ReportId) -> FileResponse:
        path = await _result_file(store, pool, caller, report_id, name)
        download = f"millcert-{report_id}-{name}" if name.startswith(("points.", "certificate.")) else None
        return FileResponse(path, media_type=media, filename=download)

    derived.__name__ = name.replace(".", "_").replace("-", "_")  # the operation's id, as before
    return derived


for _name, (_media, _summary) in DERIVED.items():
    router.add_api_route(
        f"/{{report_id}}/{_name}",
        _derived_route(_name, _media),
        methods=["GET"],
        summary=_summary,
        response_class=FileResponse,
        responses={200: {"content": {_media: {}}}, 404: PROBLEM, 410: PROBLEM},
    )


@router.get(
    "/{report_id}/junit.xml",
    summary="The report as JUnit XML, for a CI gate",
    description="One test suite: a test case per feature of the part (certified passes, not certified "
    "fails with its worst point and toolpath line, not checked is skipped), one for the tool assembly's "
    "collisions and one for the rapids through material. A check that failed or was cancelled is one "
    "test case in error. 404 while the check runs.",
    response_class=Response,
    responses={200: {"content": {"application/xml": {}}}, 404: PROBLEM, 410: PROBLEM},
)
def report_junit_xml(store: StoreDep, caller: Reader, report_id: ReportId) -> Response:
    rec = record(store, report_id, caller.sees)
    if rec.status in ACTIVE:
        raise StarletteHTTPException(404, f"report {report_id} is {rec.status}: it has no junit.xml yet")
    report = full_report(store, rec) if rec.status == "done" else None
    problem = None if report else rec.error or {"title": rec.status, "detail": f"the check ended {rec.status}"}
    seconds = float(sum(report.get("timings", {}).values())) if report else 0.0
    name = rec.filename or report_id
    entry = Entry(name, report, problem, seconds, report_id)
    headers = {"Content-Disposition": f'inline; filename="millcert-{report_id}-junit.xml"'}
    return Response(junit_xml(f"millcert {name}", [entry]), media_type="application/xml", headers=headers)


@router.get(
    "/{report_id}/report.html",
    summary="The report as a page",
    response_class=HTMLResponse,
    responses={404: PROBLEM, 410: PROBLEM},
)
def report_html(request: Request, store: StoreDep, caller: Reader, report_id: ReportId) -> HTMLResponse:
    return report_page(request, store, report_id, caller.sees)


@router.get(
    "/{report_id}/events",
    summary="Progress as server-sent events until the job ends",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/event-stream": {}}}, 404: PROBLEM},
)
async def events(
    request: Request, store: StoreDep, pool: PoolDep, caller: Reader, report_id: ReportId
) -> StreamingResponse:
    read_at = time.time()
    first = await run_in_threadpool(record, store, report_id, caller.sees)

    async def stream() -> AsyncIterator[str]:
        # the first state as read above, every later one from the notifier: one query for all
        # followers, whatever their number. Read again only when the notifier polled between
        # that read and this subscription (a change it published then would be missed).
        async with pool.notifier.follow(report_id) as changes:
            rec: JobRecord | None = first
            if pool.notifier.polled_at >= read_at:
                rec = await run_in_threadpool(store.get, report_id)
            last = None
            while rec is not None:
                state = (rec.status, rec.progress, rec.stage)
                if state != last:
                    last = state
                    yield _event("progress", rec)
                if rec.status not in ("queued", "running"):
                    yield _event(rec.status, rec)
                    return
                try:
                    rec = await asyncio.wait_for(changes.get(), HEARTBEAT_S)
                except TimeoutError:
                    if await request.is_disconnected():
                        return
                    yield ": still running\n\n"  # a comment line keeps proxies from closing the stream
                    rec = await run_in_threadpool(store.get, report_id)  # deleted meanwhile: None

    return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})


_ENCODED: dict[tuple[str, float, str], str] = {}


def _encoded(rec: JobRecord) -> str:
    key = (rec.id, rec.updated, rec.status)
    if key not in _ENCODED:
        if len(_ENCODED) > 1024:
            _ENCODED.clear()
        _ENCODED[key] = json.dumps(job_json(rec))
    return _ENCODED[key]


def _event(kind: str, rec: JobRecord) -> str:
    """One server-sent event; the JSON of a state is made once for all its followers (they
    are handed the same record)."""
    return f"event: {kind}\ndata: {_encoded(rec)}\n\n"
