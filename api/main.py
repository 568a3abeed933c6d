"""The FastAPI app (`api.main:app`): the test part, reports, the web form. A thin layer: HTTP in,
calls of service/, HTTP out; every error as RFC 9457 problem+json."""
from __future__ import annotations

import asyncio
import json
import math
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Literal

from fastapi import Depends, FastAPI, Path as PathParam, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, RedirectResponse, Response, StreamingResponse
from fastapi.templating import Jinja2Templates
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from api import problems
from api.settings import Settings, get_settings
from service import __version__, parts
from service.certify import CheckRequest, parameters_of, prepare
from service.check import CheckLimits, grid_axes
from service.errors import LimitError, MillcertError, ParameterError
from service.jobs import PoolConfig, WorkerPool, params_to_json
from service.report import ensure_file
from service.storage import Store
from service.toolpath import Limits

TEMPLATES = Jinja2Templates(directory=str(Path(__file__).parent / "templates"))
R_MAX = math.floor(parts.max_tool_radius() * 1e6) / 1e6  # the features fit the block up to this R
REPORT_ID = PathParam(pattern="^[0-9a-f]{32}$", description="report id")


@asynccontextmanager
async def lifespan(app: FastAPI):
    settings = get_settings()
    store = Store(settings.data_dir)
    pool = WorkerPool(PoolConfig(settings.data_dir, settings.workers, settings.queue_size, settings.job_timeout_s), store)
    pool.start()
    app.state.store, app.state.pool, app.state.settings = store, pool, settings
    try:
        yield
    finally:
        pool.stop()


app = FastAPI(
    title="millcert",
    version=__version__,
    summary="Certify free-form milling toolpaths against the exact test part of Thiebaut, Lartigue & Duc (1999).",
    description="Deviations are signed distances to the exact B-rep faces: e > 0 is excess (material left), "
                "e < 0 a gouge. Errors are RFC 9457 problem+json; toolpath parse errors list line and column.",
    lifespan=lifespan,
)
app.add_exception_handler(MillcertError, problems.millcert_handler)
app.add_exception_handler(RequestValidationError, problems.validation_handler)
app.add_exception_handler(StarletteHTTPException, problems.http_handler)
app.add_exception_handler(Exception, problems.unhandled_handler)

PROBLEM = {"content": {"application/problem+json": {"schema": {"$ref": "#/components/schemas/Problem"}}}}


class Problem(BaseModel):
    model_config = ConfigDict(extra="allow")
    type: str
    title: str
    status: int
    detail: str


class ParseIssueOut(BaseModel):
    line: int
    column: int
    code: str
    message: str


class Job(BaseModel):
    model_config = ConfigDict(extra="allow")
    id: str
    status: Literal["queued", "running", "done", "failed"]
    progress: float = Field(ge=0, le=1)
    error: dict | None = None


class Report(Job):
    verdict: Literal["certified", "not_certified"]
    band: dict
    parameters: dict
    software: dict
    summary: dict
    features: list[dict]
    faces: list[dict]


class ReportList(BaseModel):
    total: int
    items: list[dict]


class CheckQuery(BaseModel):
    """The parameters of a check (query parameters, or form fields from the web page)."""

    model_config = ConfigDict(extra="forbid")
    format: Literal["gcode", "apt", "json", "csv"] | None = Field(None, description="detected when absent")
    units: Literal["mm", "inch"] | None = Field(None, description="required where the file does not say")
    reference: Literal["tip", "center"] | None = Field(None, description="CL reference; G-code and APT: tip")
    tool_radius: float | None = Field(None, gt=0, le=100, description="mm; from the file's CUTTER/TLDATA when absent")
    grid_step: float = Field(0.5, ge=0.01, le=50, description="Z-buffer grid step, mm")
    chordal: float | None = Field(None, ge=0, le=10, description="Mt, mm (default 0.01)")
    scallop: float | None = Field(None, ge=0, le=10, description="hc, mm (default 0.01)")
    lower: float | None = Field(None, ge=-10, le=10, description="explicit band, mm")
    upper: float | None = Field(None, ge=-10, le=10, description="explicit band, mm")
    iso_t: float | None = Field(None, gt=0, le=10, description="ISO 1101 profile tolerance (total width t), mm")
    part_tool_radius: float | None = Field(None, ge=parts.MIN_TOOL_RADIUS, le=R_MAX,
                                           description="R of the test part (default: the tool radius)")

    def request(self) -> CheckRequest:
        return CheckRequest(**self.model_dump())


_components = {"Problem": Problem, "ParseIssue": ParseIssueOut}


def _store(request: Request) -> Store:
    return request.app.state.store


def _pool(request: Request) -> WorkerPool:
    return request.app.state.pool


SettingsDep = Annotated[Settings, Depends(get_settings)]


# ---------------------------------------------------------------------------- operations


@app.get("/healthz", tags=["operations"], summary="The service is alive")
def healthz() -> dict:
    return {"status": "ok", "version": __version__}


@app.get("/readyz", tags=["operations"], summary="The service can compute",
         responses={503: PROBLEM})
def readyz(request: Request):
    pool = _pool(request)
    if not pool.ready:
        return problems.problem(503, "Not ready", "the worker processes are still starting", headers={"Retry-After": "2"})
    return {"status": "ready", "workers": len(pool.workers), "jobs": pool.busy()}


# ---------------------------------------------------------------------------- test part

ToolRadius = Annotated[float, Query(ge=parts.MIN_TOOL_RADIUS, le=R_MAX,
                                    description=f"ball-end tool radius R of the part, mm ({parts.MIN_TOOL_RADIUS:g} to {R_MAX:g}: "
                                                "the features must fit the block)")]


def _part_call(fn, *args):
    try:
        return fn(*args)
    except parts.CadError as exc:
        raise ParameterError("tool_radius", str(exc)) from None


@app.get("/v1/testpart", tags=["test part"], summary="Parameters, bounding box, features and faces of the test part",
         responses={422: PROBLEM})
async def testpart(tool_radius: ToolRadius = 5.0) -> dict:
    fm = await run_in_threadpool(_part_call, parts.feature_map, float(tool_radius))
    return {**fm, "downloads": {
        "step": f"/v1/testpart/model.step?tool_radius={tool_radius:g}",
        "stl": f"/v1/testpart/model.stl?tool_radius={tool_radius:g}",
        "surfaces_step": f"/v1/testpart/surfaces.step?tool_radius={tool_radius:g}",
        "picture": f"/v1/testpart/picture.png?tool_radius={tool_radius:g}"}}


def _download(data: bytes, media: str, name: str) -> Response:
    return Response(data, media_type=media, headers={"Content-Disposition": f'attachment; filename="{name}"'})


@app.get("/v1/testpart/model.step", tags=["test part"], summary="The test part as STEP (AP214, mm, face names)",
         response_class=Response, responses={200: {"content": {"model/step": {}}}, 422: PROBLEM})
async def model_step(tool_radius: ToolRadius = 5.0):
    data = await run_in_threadpool(_part_call, parts.step, float(tool_radius))
    return _download(data, "model/step", f"millcert-testpart-R{tool_radius:g}.step")


@app.get("/v1/testpart/surfaces.step", tags=["test part"], summary="The surface-model variant as STEP (true gaps, overlap, missing face)",
         response_class=Response, responses={200: {"content": {"model/step": {}}}, 422: PROBLEM})
async def surfaces_step(tool_radius: ToolRadius = 5.0):
    data = await run_in_threadpool(_part_call, parts.surfaces_step, float(tool_radius))
    return _download(data, "model/step", f"millcert-testpart-surfaces-R{tool_radius:g}.step")


@app.get("/v1/testpart/model.stl", tags=["test part"], summary="The test part as binary STL (watertight)",
         response_class=Response, responses={200: {"content": {"model/stl": {}}}, 422: PROBLEM})
async def model_stl(tool_radius: ToolRadius = 5.0,
                    tolerance: Annotated[float, Query(ge=0.001, le=5, description="chordal tolerance, mm")] = 0.01,
                    angle: Annotated[float, Query(ge=1, le=90, description="angular tolerance, degrees")] = 5.0):
    data = await run_in_threadpool(_part_call, parts.stl, float(tool_radius), float(tolerance), float(angle))
    return _download(data, "model/stl", f"millcert-testpart-R{tool_radius:g}.stl")


@app.get("/v1/testpart/picture.png", tags=["test part"], summary="A render of the test part (top and isometric views)",
         response_class=Response, responses={200: {"content": {"image/png": {}}}, 422: PROBLEM})
async def picture(tool_radius: ToolRadius = 5.0):
    data = await run_in_threadpool(_part_call, parts.picture, float(tool_radius))
    return Response(data, media_type="image/png")


# ---------------------------------------------------------------------------- reference toolpaths


class ToolpathRequest(BaseModel):
    """A reference toolpath on the test part: the paper's technique a or b."""

    model_config = ConfigDict(extra="forbid")
    technique: Literal["a", "b"] = Field("a", description="a: drop-cutter zig-zag on the exact faces (inverse offset); "
                                                          "b: offset surfaces CL = CC + R n, parametric normal, no interference check")
    format: Literal["gcode", "apt", "json", "csv"] = "gcode"
    tool_radius: float = Field(5.0, ge=parts.MIN_TOOL_RADIUS, le=R_MAX, description="ball-end tool radius R, mm")
    chordal: float = Field(0.01, ge=0.0001, le=1, description="Mt: chordal deviation along a pass, mm")
    scallop: float = Field(0.01, ge=0.0001, le=1, description="hc: scallop height between passes, mm")
    reference: Literal["tip", "center"] = Field("tip", description="the CL point written out")
    curvature_aware: bool = Field(True, description="technique a: step-over fitted to the surface (else the flat one)")
    step_over: float | None = Field(None, ge=0.001, le=2 * R_MAX, description="a fixed step-over, mm, instead of one from hc")
    feed: float = Field(1000.0, gt=0, le=100_000, description="feed rate, mm/min")
    window: tuple[float, float, float, float] | None = Field(None, description="x0, y0, x1, y1: only this XY window, mm")
    part_tool_radius: float | None = Field(None, ge=parts.MIN_TOOL_RADIUS, le=R_MAX,
                                           description="R of the test part (default: the tool radius)")

    def generate(self, cache_dir: Path) -> tuple[bytes, int]:
        from service.toolpaths import GenerateParams, toolpath_file

        p = GenerateParams(technique=self.technique, tool_radius=self.tool_radius, chordal=self.chordal,
                           scallop=self.scallop, reference=self.reference, curvature_aware=self.curvature_aware,
                           step_over=self.step_over, feed=self.feed, window=self.window)
        return toolpath_file(p, self.format, self.part_tool_radius, cache_dir)


def _toolpath_response(req: ToolpathRequest, data: bytes, n: int) -> Response:
    from service.toolpaths import FORMATS

    media, ext = FORMATS[req.format]
    name = f"millcert-technique-{req.technique}-R{req.tool_radius:g}.{ext}"
    return Response(data, media_type=media, headers={"Content-Disposition": f'attachment; filename="{name}"',
                                                     "X-Millcert-CL-Points": str(n)})


@app.post("/v1/toolpaths", tags=["toolpaths"], summary="A reference toolpath on the test part (technique a or b)",
          response_class=Response, responses={200: {"description": "the toolpath file",
                                                    "content": {"text/x-gcode": {}, "text/plain": {}, "application/json": {},
                                                                "text/csv": {}}}, 422: PROBLEM})
async def create_toolpath(req: ToolpathRequest, settings: SettingsDep):
    """Generated on the exact faces and kept: the same parameters give the same file at once.
    The whole part takes some 30 s for technique a, a few for technique b."""
    data, n = await run_in_threadpool(req.generate, settings.data_dir / "toolpaths")
    return _toolpath_response(req, data, n)


# ---------------------------------------------------------------------------- reports


async def _read_body(request: Request, limit: int) -> bytes:
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise LimitError("max_upload_bytes", f"the body has {int(declared):,} bytes, over the limit of {limit:,}")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise LimitError("max_upload_bytes", f"the body is over the limit of {limit:,} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


def _prepare(data: bytes, q: CheckQuery, settings: Settings):
    limits = Limits(max_bytes=settings.max_upload_bytes, max_points=settings.max_toolpath_points)
    req = q.request()
    path, params = prepare(data, req, limits)
    # the grid size is known before the part is built: the block's extent
    xs, ys = grid_axes((0.0, 0.0, 0.0, 200.0, 200.0, 0.0), params.grid_step)
    n_grid = len(xs) * len(ys)
    if n_grid > settings.max_grid_points:
        raise LimitError("max_grid_points", f"grid_step {params.grid_step} mm gives {n_grid:,} grid points, over the "
                         f"limit of {settings.max_grid_points:,}")
    if len(path) - 1 > CheckLimits().max_segments:
        raise LimitError("max_segments", "too many toolpath segments")
    request_doc = {"check": params_to_json(params), "parameters": parameters_of(req, path, params),
                   "warnings": path.warnings[:50]}
    small = n_grid <= settings.sync_max_grid_points and len(path) <= settings.sync_max_toolpath_points
    return path, request_doc, small


def _job_json(rec, request: Request | None = None) -> dict:
    out = {"id": rec.id, "status": rec.status, "progress": rec.progress, "stage": rec.stage, "error": rec.error,
           "created": rec.created, "updated": rec.updated, "filename": rec.filename}
    if rec.verdict:
        out["verdict"] = rec.verdict
    out["links"] = {"self": f"/v1/reports/{rec.id}", "events": f"/v1/reports/{rec.id}/events",
                    "page": f"/reports/{rec.id}"}
    if rec.status == "done":
        out["links"].update({"points": f"/v1/reports/{rec.id}/points.csv", "map": f"/v1/reports/{rec.id}/map.png",
                             "html": f"/v1/reports/{rec.id}/report.html"})
    return out


def _full_report(store: Store, rec) -> dict:
    rep = json.loads((store.folder(rec.id) / "report.json").read_text())
    rep.update({"id": rec.id, "status": "done", "progress": 1.0, "error": None,
                "links": _job_json(rec)["links"], "created": rec.created, "updated": rec.updated})
    return rep


async def _submit(request: Request, data: bytes, filename: str, q: CheckQuery, settings: Settings):
    store, pool = _store(request), _pool(request)
    if not pool.has_room():
        return None, problems.problem(503, "Busy", "the job queue is full; try again shortly", headers={"Retry-After": "5"})
    path, request_doc, small = await run_in_threadpool(_prepare, data, q, settings)
    rid = await run_in_threadpool(store.create, request_doc, filename, data, path)
    done = pool.submit(rid)
    if small:
        await run_in_threadpool(done.wait, settings.sync_timeout_s)
    rec = store.get(rid)
    return rec, None


@app.post("/v1/reports", tags=["reports"], status_code=201,
          summary="Check a toolpath against the test part",
          description="The body is the toolpath file itself (G-code, APT CLDATA, JSON or CSV CL points), or a "
                      "multipart form with a `file` part and the parameters as fields. Small jobs answer 201 with "
                      "the report; large ones 202 with a job whose `Location` can be followed (polling, or the "
                      "server-sent events at `/v1/reports/{id}/events`).",
          responses={201: {"model": Report, "description": "the report"},
                     202: {"model": Job, "description": "accepted: follow Location"},
                     413: PROBLEM, 415: PROBLEM, 422: PROBLEM, 503: PROBLEM},
          openapi_extra={"requestBody": {"required": True, "content": {
              "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
              "text/plain": {"schema": {"type": "string"}},
              "multipart/form-data": {"schema": {"type": "object", "required": ["file"],
                                                 "properties": {"file": {"type": "string", "format": "binary"}}}}}}})
async def create_report(request: Request, q: Annotated[CheckQuery, Query()], settings: SettingsDep):
    ctype = request.headers.get("content-type", "")
    if ctype.startswith("multipart/form-data"):
        data, filename, fields = await _read_form(request, settings)
        if fields:
            q = _validated_query({**q.model_dump(exclude_none=True), **fields})
    else:
        data, filename = await _read_body(request, settings.max_upload_bytes), ""
    rec, busy = await _submit(request, data, filename, q, settings)
    if busy:
        return busy
    return _answer(_store(request), rec)


def _answer(store: Store, rec) -> JSONResponse:
    headers = {"Location": f"/v1/reports/{rec.id}"}
    if rec.status == "done":
        return JSONResponse(_full_report(store, rec), status_code=201, headers=headers)
    return JSONResponse(_job_json(rec), status_code=202, headers=headers)


def _validated_query(fields: dict) -> CheckQuery:
    try:
        return CheckQuery.model_validate({k: v for k, v in fields.items() if v not in ("", None)})
    except ValidationError as exc:
        raise RequestValidationError(exc.errors()) from None


async def _read_form(request: Request, settings: Settings):
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > settings.max_upload_bytes + 64 * 1024:
        raise LimitError("max_upload_bytes", f"the upload is over the limit of {settings.max_upload_bytes:,} bytes")
    try:
        form = await request.form(max_files=1, max_fields=32, max_part_size=settings.max_upload_bytes)
    except Exception as exc:  # noqa: BLE001 — malformed multipart: the client's error
        if "size" in str(exc).lower():
            raise LimitError("max_upload_bytes", f"the upload is over the limit of {settings.max_upload_bytes:,} bytes") from None
        raise ParameterError("file", f"malformed multipart form: {exc}") from None
    upload = form.get("file")
    if upload is None or isinstance(upload, str):
        raise ParameterError("file", "the form has no file part named 'file'")
    data = await upload.read()
    if len(data) > settings.max_upload_bytes:
        raise LimitError("max_upload_bytes", f"the upload is over the limit of {settings.max_upload_bytes:,} bytes")
    fields = {k: v for k, v in form.items() if k != "file" and isinstance(v, str)}
    name = Path(upload.filename or "").name[:200]  # a label only: never used as a path
    return data, name, fields


@app.get("/v1/reports", tags=["reports"], summary="Earlier reports, newest first", response_model=ReportList)
def list_reports(request: Request, limit: Annotated[int, Query(ge=1, le=500)] = 50,
                 offset: Annotated[int, Query(ge=0, le=10_000_000)] = 0):
    recs, total = _store(request).list(limit, offset)
    return {"total": total, "items": [_job_json(r) for r in recs]}


def _record(request: Request, report_id: str):
    rec = _store(request).get(report_id)
    if rec is None:
        raise StarletteHTTPException(404, f"no report {report_id}")
    return rec


@app.get("/v1/reports/{report_id}", tags=["reports"], summary="A report, or its job while it runs",
         responses={200: {"model": Report}, 404: PROBLEM})
def get_report(request: Request, report_id: Annotated[str, REPORT_ID]):
    rec = _record(request, report_id)
    if rec.status == "done":
        return JSONResponse(_full_report(_store(request), rec))
    return JSONResponse(_job_json(rec))


async def _result_file(request: Request, report_id: str, name: str) -> Path:
    rec = _record(request, report_id)
    if rec.status != "done":
        raise StarletteHTTPException(404, f"report {report_id} is {rec.status}: it has no {name} yet")
    return await run_in_threadpool(ensure_file, _store(request).folder(report_id), name)


@app.get("/v1/reports/{report_id}/points.csv", tags=["reports"], summary="Every grid point of the report",
         response_class=FileResponse, responses={200: {"content": {"text/csv": {}}}, 404: PROBLEM})
async def points_csv(request: Request, report_id: Annotated[str, REPORT_ID]):
    return FileResponse(await _result_file(request, report_id, "points.csv"), media_type="text/csv",
                        filename=f"millcert-{report_id}-points.csv")


@app.get("/v1/reports/{report_id}/map.png", tags=["reports"], summary="Status and deviation maps",
         response_class=FileResponse, responses={200: {"content": {"image/png": {}}}, 404: PROBLEM})
async def map_png(request: Request, report_id: Annotated[str, REPORT_ID]):
    return FileResponse(await _result_file(request, report_id, "map.png"), media_type="image/png")


@app.get("/v1/reports/{report_id}/report.html", tags=["reports"], summary="The report as a page",
         response_class=HTMLResponse, responses={404: PROBLEM})
def report_html(request: Request, report_id: Annotated[str, REPORT_ID]):
    return _report_page(request, report_id)


@app.get("/v1/reports/{report_id}/events", tags=["reports"], summary="Progress as server-sent events until the job ends",
         response_class=StreamingResponse, responses={200: {"content": {"text/event-stream": {}}}, 404: PROBLEM})
async def events(request: Request, report_id: Annotated[str, REPORT_ID]):
    _record(request, report_id)
    store = _store(request)

    async def stream():
        last = None
        while True:
            rec = await run_in_threadpool(store.get, report_id)
            state = (rec.status, rec.progress, rec.stage)
            if state != last:
                last = state
                yield f"event: progress\ndata: {json.dumps(_job_json(rec))}\n\n"
            if rec.status in ("done", "failed"):
                yield f"event: {rec.status}\ndata: {json.dumps(_job_json(rec))}\n\n"
                return
            if await request.is_disconnected():
                return
            await asyncio.sleep(0.25)

    return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})


# ---------------------------------------------------------------------------- web pages


@app.get("/", response_class=HTMLResponse, include_in_schema=False)
def index(request: Request):
    recs, total = _store(request).list(20, 0)
    fm = parts.feature_map(5.0)
    return TEMPLATES.TemplateResponse(request, "index.html", {"reports": recs, "total": total, "features": fm["features"],
                                                              "version": __version__})


@app.post("/form", include_in_schema=False)
async def form_submit(request: Request, settings: SettingsDep):
    try:
        data, filename, fields = await _read_form(request, settings)
        q = _validated_query(fields)
        rec, busy = await _submit(request, data, filename, q, settings)
    except (MillcertError, RequestValidationError) as exc:
        resp = problems.from_error(exc) if isinstance(exc, MillcertError) else await problems.validation_handler(request, exc)
        body = json.loads(resp.body)
        return TEMPLATES.TemplateResponse(request, "error.html", {"problem": body}, status_code=resp.status_code)
    if busy:
        return TEMPLATES.TemplateResponse(request, "error.html", {"problem": json.loads(busy.body)}, status_code=503)
    return RedirectResponse(f"/reports/{rec.id}", status_code=303)


@app.post("/toolpath-form", include_in_schema=False)
async def toolpath_form(request: Request, settings: SettingsDep):
    form = await request.form()
    fields = {k: v for k, v in form.items() if isinstance(v, str) and v.strip() != ""}
    fields["curvature_aware"] = fields.get("curvature_aware", "off") == "on"
    try:
        req = ToolpathRequest.model_validate(fields)
        data, n = await run_in_threadpool(req.generate, settings.data_dir / "toolpaths")
    except ValidationError as exc:
        err = RequestValidationError(exc.errors())
        body = json.loads((await problems.validation_handler(request, err)).body)
        return TEMPLATES.TemplateResponse(request, "error.html", {"problem": body}, status_code=422)
    except MillcertError as exc:
        body = json.loads(problems.from_error(exc).body)
        return TEMPLATES.TemplateResponse(request, "error.html", {"problem": body}, status_code=body["status"])
    return _toolpath_response(req, data, n)


@app.get("/reports/{report_id}", response_class=HTMLResponse, include_in_schema=False)
def report_page(request: Request, report_id: Annotated[str, REPORT_ID]):
    return _report_page(request, report_id)


def _report_page(request: Request, report_id: str) -> HTMLResponse:
    rec = _record(request, report_id)
    rep = _full_report(_store(request), rec) if rec.status == "done" else None
    return TEMPLATES.TemplateResponse(request, "report.html", {"rec": rec, "rep": rep, "job": _job_json(rec)})


def _openapi():
    if app.openapi_schema:
        return app.openapi_schema
    from fastapi.openapi.utils import get_openapi

    schema = get_openapi(title=app.title, version=app.version, summary=app.summary, description=app.description,
                         routes=app.routes)
    comps = schema.setdefault("components", {}).setdefault("schemas", {})
    for name, model in _components.items():
        comps[name] = model.model_json_schema(ref_template="#/components/schemas/{model}")
    # every validation error is problem+json (FastAPI documents its own JSON shape)
    for ops in schema["paths"].values():
        for op in ops.values():
            if "422" in op.get("responses", {}) or op.get("parameters"):
                op.setdefault("responses", {})["422"] = {"description": "invalid parameter (problem+json)", **PROBLEM}
    for name in ("HTTPValidationError", "ValidationError"):
        comps.pop(name, None)
    app.openapi_schema = schema
    return schema


app.openapi = _openapi
