"""The web pages: the index with its two forms (check a toolpath, make a reference toolpath),
the report page, and the sign-in page when the service has tokens. Forms post here, carry
the page's CSRF token, and answer with pages, not problem+json."""

from __future__ import annotations

import json
import re
import shutil
import time
from typing import Annotated, Any
from urllib.parse import quote

from fastapi import APIRouter, Request
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from api import problems
from api.auth import CSRF_COOKIE, SESSION_COOKIE, Caller, caller_of, check_csrf, cookie_options, rate_limited
from api.deps import LimitsDep, PoolDep, ReadersDep, SettingsDep, StoreDep
from api.rendering import VIEWER, problem_page, render, report_page
from api.routes.compare import compared
from api.routes.ops import preparing_text
from api.routes.parts import described
from api.routes.plans import MeasureQuery, list_measurements, measurement_json, new_measurement, new_plan, plan_item
from api.routes.reports import staged_upload, submit, validated_query
from api.routes.testpart import part_file_if_ready
from api.routes.toolpaths import generate_file, toolpath_response
from api.schemas import ToolpathBody
from api.tasks import TaskFailed
from api.uploads import form_to_file, read_fields, read_form
from service import __version__
from service.cmm.params import PlanParams
from service.errors import MillcertError, ParameterError, StorageError
from service.runtime import tokens
from service.runtime.parts import Parts
from service.runtime.plans import Plans
from service.runtime.storage import Store
from service.toolpath.generate.params import ToolpathRequest

router = APIRouter(include_in_schema=False)


async def _page_caller(request: Request, store: Store) -> Caller | None:
    try:
        return await caller_of(request, store)
    except StarletteHTTPException:
        return None


@router.get("/", response_class=HTMLResponse)
async def index(request: Request, store: StoreDep) -> HTMLResponse:
    caller = await _page_caller(request, store)
    if caller is None:
        return render(request, "signin.html", {"failed": bool(request.cookies.get(SESSION_COOKIE))})
    return await _index(request, store, caller, request.query_params.get("part", ""))


async def _index(
    request: Request, store: Store, caller: Caller, chosen: str, again: dict[str, Any] | None = None, status: int = 200
) -> HTMLResponse:
    """The index page; `again`: a form sent back with its problem (form_again)."""
    recs, total = await run_in_threadpool(store.list, 20, 0, caller.sees)
    fm = await part_file_if_ready(request, "feature_map", 5.0)
    parts = await run_in_threadpool(_part_rows, Parts(store), caller.sees)
    pool = request.app.state.pool
    preparing = None if pool.ready else preparing_text(pool.preparing())
    context: dict[str, Any] = {"reports": recs, "total": total, "parts": parts, "chosen": chosen,
               "features": json.loads(fm)["features"] if fm else None, "preparing": preparing,
               "version": __version__, "again": None, "values": {}, "invalid": {}}  # fmt: skip
    return render(request, "index.html", context | (again or {}), status)


async def _form_again(
    request: Request, store: Store, caller: Caller, form: str, fields: dict[str, str], filename: str, exc: Exception
) -> HTMLResponse:
    """The index page with the form that failed as it was sent: every field as typed, the
    problem above it (a file's problems with their lines), and each field that fixes it marked
    with what to fix. The status is the problem's."""
    resp = await _problem_of(request, exc)
    problem = json.loads(bytes(resp.body))
    ids = {name: (name if form == "check" else f"tp-{name}") for name in fields} | FIELD_IDS[form]
    again = {"again": form, "values": fields, "invalid": invalid_fields(problem, set(ids)), "problem": problem,
             "filename": filename, "field_ids": ids}  # fmt: skip
    return await _index(request, store, caller, fields.get("part", ""), again, resp.status_code)


def _part_rows(parts: Parts, sees: str | None) -> list[dict]:
    """The caller's parts as the page lists them (a damaged one left out)."""
    rows = []
    for doc in parts.listing(sees)[:50]:
        try:
            rec = parts.record(doc["id"])
        except StorageError:
            continue
        x0, y0, z0, x1, y1, z1 = rec["box"]
        size = f"{x1 - x0:.1f} × {y1 - y0:.1f} × {z1 - z0:.1f} mm"
        features = [f["id"] for f in rec.get("features", [])]
        rows.append({"id": doc["id"], "name": rec["name"], "faces": rec["faces"], "unit": rec["unit"],
                     "size": size, "features": features, "warnings": rec["warnings"]})  # fmt: skip
    return rows


@router.post("/form/parts")
async def part_form(request: Request, settings: SettingsDep, store: StoreDep, pool: PoolDep) -> Response:
    """A part from the page's form: described by a worker, then the page with it chosen."""
    try:
        await check_csrf(request, store, dict(request.query_params))
        caller = await rate_limited(request, await _needs_submit(request, store), settings)
        parts = Parts(store)
        staged = await run_in_threadpool(parts.stage)
        try:
            filename, _, _ = await form_to_file(request, staged / "upload.bin", settings.max_upload_bytes)
            doc, _ = await described(parts, pool, settings, staged, (filename or "part.step")[:200], caller.tenant)
        finally:
            await run_in_threadpool(shutil.rmtree, staged, True)
    except (MillcertError, RequestValidationError, StarletteHTTPException, TaskFailed) as exc:
        return await _error_page(request, exc)
    return RedirectResponse(f"/?part={doc['id']}#check", status_code=303)


async def _error_page(request: Request, exc: Exception) -> HTMLResponse:
    resp = await _problem_of(request, exc)
    return problem_page(request, json.loads(bytes(resp.body)), resp.status_code)


async def _problem_of(request: Request, exc: Exception) -> JSONResponse:
    """The problem+json answer the API would give for `exc`."""
    if isinstance(exc, ValidationError):
        exc = RequestValidationError(exc.errors())
    if isinstance(exc, StarletteHTTPException):
        resp = await problems.http_handler(request, exc)
    elif isinstance(exc, MillcertError):
        resp = problems.from_error(exc)
    elif isinstance(exc, TaskFailed):
        resp = problems.task_failed(exc.problem)
    else:
        resp = await problems.validation_handler(request, exc)
    return resp


# the forms' field ids besides their names (the check form's ids are its names, the toolpath
# form's `tp-` and its name)
FIELD_IDS = {
    "check": {n: n for n in ("file", "units", "format", "reference", "tools", "tool", "tool_radius", "skip_tools",
                             "work_offsets", "ijk")},
    "toolpath": {"curvature_aware": "tp-curv", "coolant": "tp-coolant", "spindle": "tp-spindle"},
}  # fmt: skip


def invalid_fields(problem: dict[str, Any], fields: set[str]) -> dict[str, str]:
    """Each form field that fixes the problem, with what to fix: the parameter it names, the
    parameter each of a file's problems names (else the file), the fields a validation error
    locates; the file for a limit of the upload."""
    out: dict[str, str] = {}

    def mark(name: str | None, message: str) -> None:
        if name in fields and name not in out:
            out[name] = message

    if problem.get("parameter"):
        mark(problem["parameter"], problem["detail"])
    for e in problem.get("errors") or []:
        if "line" in e:
            mark(e.get("parameter") or "file", f"line {e['line']}: {e['message']}")
        elif e.get("location"):
            mark(str(e["location"][-1]), e.get("message", "invalid"))
    if problem.get("limit") in ("max_upload_bytes", "max_bytes", "max_toolpath_points", "max_segments"):
        mark("file", problem["detail"])
    if not out:
        mark("file", problem["detail"])
    return out


@router.post("/signin")
async def signin(request: Request, settings: SettingsDep, store: StoreDep) -> Response:
    fields = await read_fields(request, settings.max_body_bytes)
    try:
        await check_csrf(request, store, fields)
    except StarletteHTTPException as exc:
        return await _error_page(request, exc)
    token = await run_in_threadpool(tokens.token_of, store, fields.get("token", "").strip())
    if token is None:
        return render(request, "signin.html", {"failed": True}, 401)
    # a session of the server's: the cookie holds its secret, never the token; its CSRF token is new
    secret, session = await run_in_threadpool(tokens.create_session, store, token)
    resp = RedirectResponse("/", status_code=303)
    lasts = round(session.expires - time.time())
    resp.set_cookie(SESSION_COOKIE, secret, max_age=lasts, **cookie_options(request))
    resp.set_cookie(CSRF_COOKIE, session.csrf, **cookie_options(request))
    return resp


@router.post("/signout")
async def signout(request: Request, settings: SettingsDep, store: StoreDep) -> Response:
    fields = await read_fields(request, settings.max_body_bytes)
    try:
        await check_csrf(request, store, fields)
    except StarletteHTTPException as exc:
        return await _error_page(request, exc)
    secret = request.cookies.get(SESSION_COOKIE, "")
    if secret:
        await run_in_threadpool(tokens.end_session, store, secret)  # the session itself ends, not just its cookie
    resp = RedirectResponse("/", status_code=303)
    resp.delete_cookie(SESSION_COOKIE, path="/")
    resp.delete_cookie(CSRF_COOKIE, path="/")
    return resp


@router.post("/form")
async def form_submit(
    request: Request, settings: SettingsDep, limits: LimitsDep, store: StoreDep, pool: PoolDep, readers: ReadersDep
) -> Response:
    caller: Caller | None = None
    fields: dict[str, str] | None = None
    filename = ""
    try:
        # the CSRF token (in the form's address) and the caller, before a byte of the body is read
        await check_csrf(request, store, dict(request.query_params))
        caller = await rate_limited(request, await _needs_submit(request, store), settings)
        folder, filename, fields = await staged_upload(request, store, pool, settings)
        try:
            fields.pop("csrf", None)
            req = validated_query(fields)
        except BaseException:
            await run_in_threadpool(shutil.rmtree, folder, True)
            raise
        rec = await submit(store, pool, readers, (folder, filename), req, settings, limits, caller)
    except (MillcertError, RequestValidationError, StarletteHTTPException, TaskFailed) as exc:
        if caller is None or fields is None:  # refused before the form was read: nothing typed to keep
            return await _error_page(request, exc)
        return await _form_again(request, store, caller, "check", fields, filename, exc)
    return RedirectResponse(f"/reports/{rec.id}", status_code=303)


async def _needs_submit(request: Request, store: Store) -> Caller:
    caller = await caller_of(request, store)
    if not caller.may("submit"):
        raise StarletteHTTPException(403, "this token may not submit work")
    return caller


@router.post("/toolpath-form")
async def toolpath_form(
    request: Request, settings: SettingsDep, limits: LimitsDep, store: StoreDep, pool: PoolDep
) -> Response:
    caller: Caller | None = None
    form: dict[str, str] | None = None
    try:
        form = await read_fields(request, settings.max_body_bytes)
        await check_csrf(request, store, form)
        caller = await rate_limited(request, await _needs_submit(request, store), settings)
        fields: dict[str, str | bool] = {k: v for k, v in form.items() if k != "csrf" and v.strip() != ""}
        for box in ("curvature_aware", "coolant"):  # a checkbox is sent when checked only
            fields[box] = fields.get(box, "off") == "on"
        req = ToolpathRequest(**ToolpathBody.model_validate(fields).model_dump())
        data, n = await generate_file(req, settings, limits, pool, caller, store)
    except (ValidationError, MillcertError, StarletteHTTPException, TaskFailed) as exc:
        if caller is None or form is None:
            return await _error_page(request, exc)
        typed = {k: v for k, v in form.items() if k != "csrf"}
        return await _form_again(request, store, caller, "toolpath", typed, "", exc)
    return toolpath_response(req, data, n)


ReportPath = Annotated[str, PathParam(pattern="^[0-9a-f]{32}$")]


@router.get("/reports/{report_id}", response_class=HTMLResponse)
async def report(request: Request, store: StoreDep, report_id: ReportPath) -> Response:
    caller = await _page_caller(request, store)
    if caller is None:
        return RedirectResponse("/", status_code=303)
    try:
        return await run_in_threadpool(report_page, request, store, report_id, caller.sees)
    except MillcertError as exc:
        resp = problems.from_error(exc)
        return problem_page(request, json.loads(bytes(resp.body)), resp.status_code)


@router.get("/reports/{report_id}/compare", response_class=HTMLResponse)
async def compare_choice(request: Request, store: StoreDep, report_id: ReportPath) -> Response:
    """The report page's "compare with" form (GET, ?with=<id>&threshold=): to the comparison."""
    other = request.query_params.get("with", "")
    threshold = request.query_params.get("threshold", "") or "0.001"
    if not re.fullmatch("[0-9a-f]{32}", other):
        return await _error_page(request, ParameterError("with", "choose a report to compare this one with"))
    return RedirectResponse(f"/reports/{report_id}/compare/{other}?threshold={quote(threshold)}", status_code=303)


@router.get("/reports/{report_id}/compare/{other_id}", response_class=HTMLResponse)
async def compare_page(
    request: Request, store: StoreDep, pool: PoolDep, settings: SettingsDep, report_id: ReportPath, other_id: ReportPath
) -> Response:
    """Report b against report a: both verdicts, the counts of changes, the features and faces
    that changed, the difference map, the largest changes with their lines."""
    caller = await _page_caller(request, store)
    if caller is None:
        return RedirectResponse("/", status_code=303)
    try:
        threshold = float(request.query_params.get("threshold", "0.001"))
        if not 0 < threshold <= 10:
            raise ValueError
    except ValueError:
        return await _error_page(request, ParameterError("threshold", "a number of mm, over 0 and at most 10"))
    try:
        doc = await compared(store, pool, settings, caller, report_id, other_id, threshold)
    except (MillcertError, StarletteHTTPException, TaskFailed) as exc:
        return await _error_page(request, exc)
    return render(request, "compare.html", {"c": doc})


@router.post("/reports/{report_id}/probe-plan")
async def plan_form(request: Request, report_id: ReportPath, settings: SettingsDep, store: StoreDep) -> Response:
    try:
        fields = await read_fields(request, settings.max_body_bytes)
        await check_csrf(request, store, fields)
        caller = await rate_limited(request, await _needs_submit(request, store), settings)
        default = PlanParams()
        spacing = float(fields.get("spacing") or default.spacing)
        tip = float(fields.get("tip_diameter") or default.tip_diameter)
        params = PlanParams(spacing=spacing, tip_diameter=tip, shaft_diameter=min(default.shaft_diameter, 0.7 * tip))
        doc = await new_plan(request, report_id, params, caller)
    except ValueError as exc:
        if isinstance(exc, MillcertError):
            return await _error_page(request, exc)
        return await _error_page(request, ParameterError("form", "spacing and tip diameter must be numbers"))
    except (MillcertError, StarletteHTTPException) as exc:
        return await _error_page(request, exc)
    return RedirectResponse(f"/probe-plans/{doc['id']}", status_code=303)


@router.get("/probe-plans/{plan_id}", response_class=HTMLResponse)
async def plan_page(request: Request, plan_id: ReportPath, store: StoreDep, pool: PoolDep) -> Response:
    caller = await _page_caller(request, store)
    if caller is None:
        return RedirectResponse("/", status_code=303)
    try:
        plans = Plans(store)
        doc = await run_in_threadpool(plan_item, plans, pool, caller, plan_id)
        left_out = []
        if doc["status"] == "done":
            left_out = json.loads(plans.read(plan_id, None, "plan.json"))["left_out"][:200]
        listing = await run_in_threadpool(list_measurements, request, plan_id, pool, caller)
    except (MillcertError, StarletteHTTPException) as exc:
        return await _error_page(request, exc)
    return render(request, "plan.html", {"plan": doc, "left_out": left_out, "measurements": listing["items"]})


@router.post("/probe-plans/{plan_id}/measure")
async def measure_form(request: Request, plan_id: ReportPath, settings: SettingsDep, store: StoreDep) -> Response:
    try:
        # the CSRF token (in the form's address) and the caller, before the body is read
        await check_csrf(request, store, dict(request.query_params))
        caller = await rate_limited(request, await _needs_submit(request, store), settings)
        data, _, fields = await read_form(request, settings.max_upload_bytes)
        q = MeasureQuery.model_validate({k: v for k, v in fields.items() if k != "csrf" and v.strip()})
        mid = await new_measurement(request, plan_id, data, q, caller)
    except ValidationError as exc:
        return await _error_page(request, exc)
    except (MillcertError, StarletteHTTPException) as exc:
        return await _error_page(request, exc)
    return RedirectResponse(f"/probe-plans/{plan_id}/measurements/{mid}", status_code=303)


@router.get("/probe-plans/{plan_id}/measurements/{measurement_id}", response_class=HTMLResponse)
async def measurement_page(
    request: Request, plan_id: ReportPath, measurement_id: ReportPath, store: StoreDep, pool: PoolDep
) -> Response:
    caller = await _page_caller(request, store)
    if caller is None:
        return RedirectResponse("/", status_code=303)
    try:
        doc = await run_in_threadpool(measurement_json, Plans(store), pool, caller, plan_id, measurement_id)
        plan = await run_in_threadpool(Plans(store).get, plan_id, None, caller.sees)
    except (MillcertError, StarletteHTTPException) as exc:
        return await _error_page(request, exc)
    context = {"m": doc, "report_id": (plan or {}).get("report_id"), "viewer": VIEWER.exists()}
    return render(request, "measurement.html", context)
