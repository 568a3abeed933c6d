"""The web pages: the index with its two forms (check a toolpath, make a reference toolpath)
and the report page. Forms post here and answer with pages, not problem+json."""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, Request
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool

from api import problems
from api.deps import LimitsDep, PoolDep, SettingsDep, StoreDep
from api.pages import TEMPLATES, problem_page, report_page
from api.routes.reports import submit, validated_query
from api.routes.toolpaths import generate_file, toolpath_response
from api.schemas import ToolpathBody
from api.uploads import read_form
from cad import catalog
from service import __version__
from service.errors import MillcertError
from service.toolpath.generate import ToolpathRequest

router = APIRouter(include_in_schema=False)


@router.get("/", response_class=HTMLResponse)
def index(request: Request, store: StoreDep) -> HTMLResponse:
    recs, total = store.list(20, 0)
    fm = catalog.feature_map(5.0)
    return TEMPLATES.TemplateResponse(
        request, "index.html", {"reports": recs, "total": total, "features": fm["features"], "version": __version__}
    )


async def _error_page(request: Request, exc: Exception) -> HTMLResponse:
    if isinstance(exc, ValidationError):
        exc = RequestValidationError(exc.errors())
    resp = (
        problems.from_error(exc) if isinstance(exc, MillcertError) else await problems.validation_handler(request, exc)
    )
    return problem_page(request, json.loads(bytes(resp.body)), resp.status_code)


@router.post("/form")
async def form_submit(
    request: Request, settings: SettingsDep, limits: LimitsDep, store: StoreDep, pool: PoolDep
) -> Response:
    try:
        data, filename, fields = await read_form(request, settings.max_upload_bytes)
        req = validated_query(fields)
        rec = await submit(store, pool, data, filename, req, settings, limits)
    except (MillcertError, RequestValidationError) as exc:
        return await _error_page(request, exc)
    if isinstance(rec, JSONResponse):
        return problem_page(request, json.loads(bytes(rec.body)), 503)
    return RedirectResponse(f"/reports/{rec.id}", status_code=303)


@router.post("/toolpath-form")
async def toolpath_form(request: Request, settings: SettingsDep, limits: LimitsDep) -> Response:
    form = await request.form()
    fields: dict[str, str | bool] = {k: v for k, v in form.items() if isinstance(v, str) and v.strip() != ""}
    fields["curvature_aware"] = fields.get("curvature_aware", "off") == "on"
    try:
        req = ToolpathRequest(**ToolpathBody.model_validate(fields).model_dump())
        data, n = await run_in_threadpool(generate_file, req, settings, limits)
    except (ValidationError, MillcertError) as exc:
        return await _error_page(request, exc)
    return toolpath_response(req, data, n)


@router.get("/reports/{report_id}", response_class=HTMLResponse)
def report(
    request: Request, store: StoreDep, report_id: Annotated[str, PathParam(pattern="^[0-9a-f]{32}$")]
) -> HTMLResponse:
    return report_page(request, store, report_id)
