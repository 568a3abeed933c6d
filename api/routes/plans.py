"""The machining-process link over HTTP: a CMM probe plan of a report (DMIS program and CSV,
made by a worker), measured results posted against it (DMIS or CSV, read strictly at once),
and the measurement report with the three-way split (part, CAM, process)."""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from api.auth import Caller, Reader, Submission
from api.deps import PoolDep, SettingsDep
from api.params import model_of
from api.prefer import PreferHeader, wait_of
from api.routes.reports import ReportId, finished
from api.schemas import PROBLEM
from api.uploads import read_body
from api.views import record
from cad.layout import TestPartParams
from service.check.params import CheckParams
from service.cmm.measure import read_measurements
from service.cmm.params import PlanParams
from service.errors import ParseError, ParseIssue, StorageError
from service.runtime.jobs import Task, WorkerPool
from service.runtime.plans import ACTIVE, Plans
from service.runtime.storage import Store

router = APIRouter(tags=["probe plans"])
PlanBody = model_of(PlanParams, "PlanBody", "The parameters of a probe plan (every one optional).")
Id = Annotated[str, PathParam(pattern="^[0-9a-f]{32}$")]
FILES = {"program.dmi": "text/plain; charset=utf-8", "points.csv": "text/csv", "plan.json": "application/json"}


def _plans(request: Request) -> Plans:
    return Plans(request.app.state.store)


def plan_item(plans: Plans, pool: WorkerPool, caller: Caller, plan_id: str, measurement_id: str | None = None) -> dict:
    """The stored plan or measurement the caller may see (404 otherwise); one left queued or
    running by a service that stopped is failed now, with the reason."""
    doc = plans.get(plan_id, measurement_id, caller.sees)
    if doc is None:
        what = f"probe plan {plan_id}" + (f", measurement {measurement_id}" if measurement_id else "")
        raise StarletteHTTPException(404, f"no {what}")
    task = measurement_id or plan_id
    if doc["status"] in ACTIVE and pool.active(task) is None:
        error = {"title": "Interrupted", "status": 500, "detail": "the service stopped before it ended: ask again"}
        plans.update(plan_id, measurement_id, status="failed", error=error)
        doc = plans.get(plan_id, measurement_id) or doc
    return doc


def file_links(base: str, names: Iterable[str]) -> dict[str, str]:
    """A resource's file links: program.dmi → {"program": base/program.dmi}."""
    return {name.split(".")[0]: f"{base}/{name}" for name in names}


def _plan_json(doc: dict) -> dict[str, Any]:
    out: dict[str, Any] = {k: doc.get(k) for k in ("id", "report_id", "status", "created", "updated", "error")}
    out.update(parameters=doc.get("parameters"), summary=doc.get("summary"))
    base = f"/v1/probe-plans/{doc['id']}"
    links = {"self": base, "measurements": base + "/measurements"}
    if doc["status"] == "done":
        links.update(file_links(base, FILES))
    out["links"] = links
    return out


@router.post(
    "/v1/reports/{report_id}/probe-plans",
    status_code=201,
    summary="A CMM probe plan from the report's CL points (DMIS program and CSV)",
    description="Answers at once, 202 with the plan being made; with `Prefer: wait=N` it is waited for up "
    "to N seconds and answered 201.",
    responses={201: {"description": "the plan"}, 202: {"description": "being made: follow Location"}, 404: PROBLEM},
)
async def create_plan(
    request: Request,
    report_id: ReportId,
    settings: SettingsDep,
    caller: Submission,
    body: PlanBody | None = None,  # type: ignore[valid-type]
    prefer: PreferHeader = None,
) -> JSONResponse:
    params = PlanParams(**(body.model_dump(exclude_none=True) if body else {}))  # type: ignore[attr-defined]
    wait = wait_of(prefer, settings)
    doc = await new_plan(request, report_id, params, caller, wait.seconds)
    code = 201 if doc["status"] not in ACTIVE else 202
    headers = {"Location": f"/v1/probe-plans/{doc['id']}", **wait.headers()}
    return JSONResponse(_plan_json(doc), status_code=code, headers=headers)


async def new_plan(request: Request, report_id: str, params: PlanParams, caller: Caller, wait_s: float = 0.0) -> dict:
    """A plan of a done report, made by a worker (waited for up to `wait_s`)."""
    store: Store = request.app.state.store
    pool: WorkerPool = request.app.state.pool
    rec = await run_in_threadpool(record, store, report_id, caller.sees)
    if rec.status != "done":
        raise StarletteHTTPException(409, f"report {report_id} is {rec.status}: a plan needs a done report")
    toolpath = (await run_in_threadpool(store.verified, rec, "toolpath.npz")).read_bytes()
    check = CheckParams.from_json(rec.request["check"])
    if not isinstance(check.part, TestPartParams):
        why = "probe plans are made on the test part's reports only: this report is against a part of yours"
        raise StarletteHTTPException(422, why)
    state = {
        "report_id": report_id,
        "tenant": rec.tenant,
        "parameters": {k: getattr(params, k) for k in PlanParams.__dataclass_fields__},
        "tool_radius": check.tool_radius,
        "part_tool_radius": check.part.tool_radius,
    }
    plans = _plans(request)
    slot = pool.reserve(caller.tenant)
    try:
        pid = await run_in_threadpool(plans.create, state, {"toolpath.npz": toolpath})
    except BaseException:
        pool.release(slot)
        raise
    await finished(pool.submit(Task("plan", pid, caller.tenant), slot), wait_s)
    doc: dict = await run_in_threadpool(plan_item, plans, pool, caller, pid)
    return doc


@router.get("/v1/reports/{report_id}/probe-plans", summary="The probe plans of a report", responses={404: PROBLEM})
def list_plans(request: Request, report_id: ReportId, pool: PoolDep, caller: Reader) -> dict[str, Any]:
    record(request.app.state.store, report_id, caller.sees)  # 404 for a report the caller cannot see
    plans = _plans(request)
    docs = [plan_item(plans, pool, caller, d["id"]) for d in plans.listing(report_id, caller.sees)]
    items = [_plan_json(d) for d in docs]
    return {"total": len(items), "items": items}


@router.get("/v1/probe-plans/{plan_id}", summary="A probe plan", responses={404: PROBLEM})
def get_plan(request: Request, plan_id: Id, pool: PoolDep, caller: Reader) -> dict[str, Any]:
    return _plan_json(plan_item(_plans(request), pool, caller, plan_id))


def _plan_file(name: str):  # type: ignore[no-untyped-def]
    def read(request: Request, plan_id: Id, pool: PoolDep, caller: Reader) -> Response:
        plans = _plans(request)
        doc = plan_item(plans, pool, caller, plan_id)
        if doc["status"] != "done":
            raise StarletteHTTPException(404, f"probe plan {plan_id} is {doc['status']}: it has no {name}")
        return Response(plans.read(plan_id, None, name), media_type=FILES[name])

    return read


for _name, _what in (
    ("program.dmi", "The plan as a DMIS program"),
    ("points.csv", "The plan's points: label,feature,face,x,y,z,i,j,k"),
    ("plan.json", "The plan as data, with the points left out and their reasons"),
):
    router.add_api_route(
        f"/v1/probe-plans/{{plan_id}}/{_name}",
        _plan_file(_name),
        methods=["GET"],
        summary=_what,
        response_class=Response,
        responses={200: {"content": {FILES[_name].split(";")[0]: {}}}, 404: PROBLEM},
    )


@router.get("/v1/probe-plans/{plan_id}/measurements", summary="The measurements of a plan", responses={404: PROBLEM})
def list_measurements(request: Request, plan_id: Id, pool: PoolDep, caller: Reader) -> dict[str, Any]:
    plans = _plans(request)
    plan_item(plans, pool, caller, plan_id)
    folder = plans.folder(plan_id) / "measurements"
    ids = sorted(p.name for p in folder.iterdir() if len(p.name) == 32) if folder.is_dir() else []
    items = [measurement_json(plans, pool, caller, plan_id, mid, full=False) for mid in ids]
    return {"total": len(items), "items": sorted(items, key=lambda m: m["created"])}


class MeasureQuery(BaseModel):
    units: Literal["mm", "inch"] | None = Field(None, description="the results' units where the file does not say")
    points: Literal["surface", "tip_centre"] = Field("surface", description="what the measured points are")
    machine_tolerance: float = Field(0.01, gt=0, le=10, description="|m| allowed for the process, mm")
    chordal: float | None = Field(None, ge=0, le=10, description="Mt of the band, mm")
    scallop: float | None = Field(None, ge=0, le=10, description="hc of the band, mm")


@router.post(
    "/v1/probe-plans/{plan_id}/measurements",
    status_code=201,
    summary="Measured results (DMIS or CSV) against a plan: the three-way split",
    description="Answers at once, 202 with the measurement being split; with `Prefer: wait=N` it is waited "
    "for up to N seconds and answered 201.",
    responses={
        201: {"description": "the measurement report"},
        202: {"description": "being split: follow Location"},
        404: PROBLEM,
        413: PROBLEM,
        422: PROBLEM,
    },
    openapi_extra={"requestBody": {"required": True, "content": {"text/plain": {"schema": {"type": "string"}}}}},
)
async def create_measurement(
    request: Request,
    plan_id: Id,
    q: Annotated[MeasureQuery, Query()],
    pool: PoolDep,
    settings: SettingsDep,
    caller: Submission,
    prefer: PreferHeader = None,
) -> JSONResponse:
    data = await read_body(request, settings.max_upload_bytes)
    wait = wait_of(prefer, settings)
    mid = await new_measurement(request, plan_id, data, q, caller, wait.seconds)
    doc = await run_in_threadpool(measurement_json, _plans(request), pool, caller, plan_id, mid)
    return JSONResponse(
        doc,
        status_code=201 if doc["status"] not in ACTIVE else 202,
        headers={"Location": f"/v1/probe-plans/{plan_id}/measurements/{mid}", **wait.headers()},
    )


async def new_measurement(
    request: Request, plan_id: str, data: bytes, q: MeasureQuery, caller: Caller, wait_s: float = 0.0
) -> str:
    """Measured results against a plan: read strictly now (422 with the line, nothing stored),
    then split by a worker (waited for up to `wait_s`); the measurement's id."""
    pool: WorkerPool = request.app.state.pool
    plans = _plans(request)
    doc = await run_in_threadpool(plan_item, plans, pool, caller, plan_id)
    if doc["status"] != "done":
        raise StarletteHTTPException(409, f"probe plan {plan_id} is {doc['status']}")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ParseError([ParseIssue(1, 1, "encoding", "the results are not UTF-8 text")], "results") from None
    plan = json.loads(await run_in_threadpool(plans.read, plan_id, None, "plan.json"))
    await run_in_threadpool(read_measurements, text, {p["label"] for p in plan["points"]}, q.units)  # 422 now
    slot = pool.reserve(caller.tenant)
    try:
        state = {"plan_id": plan_id, "tenant": doc["tenant"], **q.model_dump()}
        mid = await run_in_threadpool(plans.create, state, {"upload.bin": data}, plan_id)
    except BaseException:
        pool.release(slot)
        raise
    await finished(pool.submit(Task("measure", mid, caller.tenant, {"plan_id": plan_id}), slot), wait_s)
    return mid


def measurement_json(
    plans: Plans, pool: WorkerPool, caller: Caller, plan_id: str, mid: str, full: bool = True
) -> dict[str, Any]:
    doc = plan_item(plans, pool, caller, plan_id, mid)
    out: dict[str, Any] = {k: doc.get(k) for k in ("id", "plan_id", "status", "created", "updated", "error")}
    out["summary"] = doc.get("summary")
    base = f"/v1/probe-plans/{plan_id}/measurements/{mid}"
    links = {"self": base}
    if doc["status"] == "done" and full:
        try:
            out["report"] = json.loads(plans.read(plan_id, mid, "measurement.json"))
        except (OSError, ValueError) as exc:
            raise StorageError("damaged", "stored measurement damaged") from exc
    if doc["status"] == "done":
        links.update(file_links(base, MEASUREMENT_FILES))
    out["links"] = links
    return out


@router.get(
    "/v1/probe-plans/{plan_id}/measurements/{measurement_id}",
    summary="A measurement report: e_m, e_s and m per point, per feature, overall",
    responses={404: PROBLEM},
)
def get_measurement(request: Request, plan_id: Id, measurement_id: Id, pool: PoolDep, caller: Reader) -> dict:
    return measurement_json(_plans(request), pool, caller, plan_id, measurement_id)


MEASUREMENT_FILES = {
    "points.csv": ("text/csv", "Every measured point: its nominal point, e_measured, e_simulated, machine_error"),
    "maps.png": ("image/png", "e_m, e_s and m side by side on the part's top view"),
}


def _measurement_file(name: str, media: str):  # type: ignore[no-untyped-def]
    def read(request: Request, plan_id: Id, measurement_id: Id, pool: PoolDep, caller: Reader) -> Response:
        plans = _plans(request)
        doc = plan_item(plans, pool, caller, plan_id, measurement_id)
        if doc["status"] != "done":
            raise StarletteHTTPException(404, f"measurement {measurement_id} is {doc['status']}: it has no {name}")
        try:
            body = plans.read(plan_id, measurement_id, name)
        except FileNotFoundError:  # a measurement made before the file existed
            raise StarletteHTTPException(404, f"measurement {measurement_id} has no {name}") from None
        return Response(body, media_type=media)

    read.__name__ = "measurement_" + name.replace(".", "_")
    return read


for _name, (_media, _what) in MEASUREMENT_FILES.items():
    router.add_api_route(
        f"/v1/probe-plans/{{plan_id}}/measurements/{{measurement_id}}/{_name}",
        _measurement_file(_name, _media),
        methods=["GET"],
        summary=_what,
        response_class=Response,
        responses={200: {"content": {_media: {}}}, 404: PROBLEM},
    )
