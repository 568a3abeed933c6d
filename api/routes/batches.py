"""Batches: many toolpaths with shared parameters (a zip, or a multipart form of `file` parts),
one report each, a summary table and a JUnit XML result for a CI gate
(service.runtime.batches)."""

from __future__ import annotations

import asyncio
import dataclasses
import shutil
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import JSONResponse, PlainTextResponse, Response
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from api.auth import Caller, Reader, Submission, Submitter
from api.deps import LimitsDep, PoolDep, ReadersDep, SettingsDep, StoreDep
from api.problems import problem_of
from api.routes.reports import UPLOAD_PROBLEMS, admission, admit, model_for, read_staged, read_task, validated_query
from api.schemas import PROBLEM, BatchList, BatchOut, BatchQuery
from api.settings import Settings
from api.uploads import body_to_file, form_files_to
from service.check.params import CheckRequest
from service.errors import BusyError, MillcertError, StorageError
from service.runtime.batches import ARCHIVE_TYPES, batch_junit, batch_view, summary_csv
from service.runtime.jobs import Task, WorkerPool
from service.runtime.readers import ReaderPool, ReadTask
from service.runtime.schema import ACTIVE
from service.runtime.storage import Store

router = APIRouter(prefix="/v1/batches", tags=["batches"])
BatchId = Annotated[str, PathParam(pattern="^[0-9a-f]{32}$", description="batch id")]


def _items(store: Store, reads: list[dict], tenant: str, owner: str, settings: Settings) -> list[dict]:
    """Each file read as a queued report made of its stage, or its problem; a store fault undoes
    the reports made so far (nothing half-made)."""
    items: list[dict] = []
    try:
        for r in reads:
            if "error" in r:
                items.append({"name": r["name"], "problem": problem_of(r["error"])})
                continue
            # a batch's checks run one after the other: its share of the queue is its one slot
            kept = dataclasses.replace(admission(r, settings), tenant_jobs=0)
            rid = store.create_staged(r["request"], r["name"], Path(r["folder"]), tenant, owner, kept)
            items.append({"name": r["name"], "report": rid})
    except BaseException:
        for it in items:
            if "report" in it:
                store.delete(it["report"])
        raise
    return items


async def _read_each(readers: ReaderPool, staged: list[tuple[str, Path]], tasks: list[ReadTask]) -> list[dict]:
    """The form's files read by the reader processes at once: each one's read, or its refusal."""

    async def one(name: str, folder: Path, task: ReadTask) -> dict:
        try:
            return {"name": name, "folder": str(folder), **(await read_staged(readers, task))}
        except (StorageError, BusyError):
            raise
        except MillcertError as exc:
            return {"name": name, "error": exc}

    return list(await asyncio.gather(*(one(n, f, t) for (n, f), t in zip(staged, tasks, strict=True))))


@router.post(
    "",
    status_code=202,
    summary="Check many toolpaths with the same parameters",
    description="The body is a zip archive of toolpath files (`application/zip`), or a multipart form "
    "with one `file` part per toolpath and the parameters as fields (or the query). Each file becomes "
    "a report of its own; a file the reader refuses is an item with its problem. Answers 202 with the "
    "batch; follow `Location` until its status is `done`, then read `junit.xml` for a CI gate.",
    responses={202: {"model": BatchOut, "description": "accepted: follow Location"}, **UPLOAD_PROBLEMS},
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {
                "application/zip": {"schema": {"type": "string", "format": "binary"}},
                "multipart/form-data": {
                    "schema": {
                        "type": "object",
                        "required": ["file"],
                        "properties": {"file": {"type": "array", "items": {"type": "string", "format": "binary"}}},
                    }
                },
            },
        }
    },
)
async def create_batch(
    request: Request,
    q: Annotated[BatchQuery, Query()],
    settings: SettingsDep,
    limits: LimitsDep,
    store: StoreDep,
    pool: PoolDep,
    readers: ReadersDep,
    caller: Submission,
) -> JSONResponse:
    shared = q.model_dump(exclude_none=True, exclude={"name"})
    req, name = CheckRequest(**q.model_dump(exclude={"name"})), str(q.model_dump()["name"])
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    folders: list[Path] = []  # what was staged: gone after, whatever happens
    try:
        if kind == "multipart/form-data":
            staged, fields = await form_files_to(
                request, store.stage, settings.max_batch_bytes, settings.max_upload_bytes, settings.max_batch_files
            )
            folders += [f for _, f in staged]
            name = fields.pop("name", name)[:200]
            if fields:
                shared = {**shared, **fields}
                req = validated_query(shared)
            model = await model_for(store, req, caller)
            tasks = [read_task("toolpath", f, req, limits, settings, model) for _, f in staged]
            reads = await _read_each(readers, staged, tasks)
        elif kind in ARCHIVE_TYPES or kind == "application/octet-stream":
            archive = await run_in_threadpool(store.stage)
            folders.append(archive)
            await body_to_file(request, archive / "upload.bin", settings.max_batch_bytes, "max_batch_bytes")
            # the archive unpacked, counted, sized and every file read by a reader process
            model = await model_for(store, req, caller)
            task = read_task("archive", archive, req, limits, settings, model)
            reads = (await read_staged(readers, task))["items"]
        else:
            raise StarletteHTTPException(415, "a batch is a zip archive (application/zip) or a multipart form")
        size = sum((Path(r["folder"]) / "upload.bin").stat().st_size for r in reads if "folder" in r)
        await admit(store, pool, settings, caller, size)
        slot = pool.reserve(caller.tenant)  # one slot: the batch's checks run one after the other
        try:
            items = await run_in_threadpool(_items, store, reads, caller.tenant, pool.instance, settings)
            request_doc = {"parameters": shared}
            bid = await run_in_threadpool(store.create_batch, name, request_doc, items, caller.tenant)
        except BaseException:
            pool.release(slot)
            raise
    finally:
        for f in folders:
            await run_in_threadpool(shutil.rmtree, f, True)
    reports = [it["report"] for it in items if "report" in it]
    if reports:
        pool.submit(Task("batch", bid, caller.tenant, {"items": reports}), slot)
    else:
        pool.release(slot)
    view = await run_in_threadpool(_view, store, bid, caller)
    return JSONResponse(view, status_code=202, headers={"Location": f"/v1/batches/{bid}"})


def _batch(store: Store, batch_id: str, caller: Caller) -> dict:
    batch = store.get_batch(batch_id, caller.sees)
    if batch is None:
        raise StarletteHTTPException(404, f"no batch {batch_id}")
    return batch


def _view(store: Store, batch_id: str, caller: Caller) -> dict[str, Any]:
    return batch_view(store, _batch(store, batch_id, caller))


@router.get("", summary="Earlier batches, newest first", response_model=BatchList, responses={410: PROBLEM})
def list_batches(
    store: StoreDep,
    caller: Reader,
    limit: Annotated[int, Query(ge=1, le=100)] = 20,
    offset: Annotated[int, Query(ge=0, le=10_000_000)] = 0,
) -> dict[str, Any]:
    batches, total = store.list_batches(limit, offset, caller.sees)
    return {"total": total, "items": [batch_view(store, b) for b in batches]}


@router.get(
    "/{batch_id}",
    summary="A batch: its state, verdict and summary table",
    response_model=BatchOut,
    responses={404: PROBLEM, 410: PROBLEM},
)
def get_batch(store: StoreDep, caller: Reader, batch_id: BatchId) -> dict[str, Any]:
    return _view(store, batch_id, caller)


def _done(store: Store, batch_id: str, caller: Caller) -> dict:
    batch = _batch(store, batch_id, caller)
    view = batch_view(store, batch)
    if view["status"] != "done":
        left = view["counts"].get("queued", 0) + view["counts"].get("running", 0)
        raise StarletteHTTPException(
            409,
            f"the batch is still running: {left} of {len(view['items'])} checks to go; follow /v1/batches/{batch_id}",
        )
    return batch


@router.get(
    "/{batch_id}/junit.xml",
    summary="The batch as JUnit XML: a suite per toolpath, a case per feature",
    response_class=PlainTextResponse,
    responses={200: {"content": {"application/xml": {}}}, 404: PROBLEM, 409: PROBLEM, 410: PROBLEM},
)
def batch_junit_xml(store: StoreDep, caller: Reader, batch_id: BatchId) -> Response:
    batch = _done(store, batch_id, caller)
    return Response(batch_junit(store, batch), media_type="application/xml")


@router.get(
    "/{batch_id}/summary.csv",
    summary="The batch's summary table, a row per toolpath",
    response_class=PlainTextResponse,
    responses={200: {"content": {"text/csv": {}}}, 404: PROBLEM, 410: PROBLEM},
)
def batch_summary_csv(store: StoreDep, caller: Reader, batch_id: BatchId) -> Response:
    view = _view(store, batch_id, caller)
    return Response(
        summary_csv(view),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="millcert-batch-{batch_id}.csv"'},
    )


@router.delete(
    "/{batch_id}",
    status_code=204,
    summary="Delete a batch and its reports (checks still queued or running are cancelled first)",
    responses={204: {"description": "deleted"}, 404: PROBLEM},
)
def delete_batch(store: StoreDep, pool: PoolDep, caller: Submitter, batch_id: BatchId) -> Response:
    batch = _batch(store, batch_id, caller)
    _cancel_items(store, pool, batch)
    for it in batch["items"]:
        if it.get("report"):
            store.delete(it["report"])
    store.delete_batch(batch_id)
    return Response(status_code=204)


def _cancel_items(store: Store, pool: WorkerPool, batch: dict) -> None:
    for it in batch["items"]:
        rec = store.get(it["report"]) if it.get("report") else None
        if rec is not None and rec.status in ACTIVE:
            pool.cancel(rec.id)
