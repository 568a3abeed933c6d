"""The FastAPI application: the routers, the lifespan (store and worker pool; open mode only
on loopback), the guards (body limits, security headers), the error handlers (every error as
RFC 9457 problem+json) and the OpenAPI document."""

from __future__ import annotations

import ipaddress
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from api import problems
from api.auth import OpenModeGuard
from api.middleware import BodyLimit, SecurityHeaders
from api.routes import batches, compare, docs, ops, pages, parts, plans, reports, testpart, toolpaths
from api.schemas import COMPONENTS, PROBLEM
from api.settings import get_settings
from api.tasks import TaskFailed
from service import __version__
from service.errors import MillcertError
from service.runtime import tokens
from service.runtime.jobs import PoolConfig, WorkerPool
from service.runtime.readers import ReaderConfig, ReaderPool, ReadFailed
from service.runtime.storage import Store


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    settings = get_settings()
    store = Store(settings.data_dir, settings.database_url)
    if not is_loopback(settings.host) and not tokens.closed(store):
        raise SystemExit(
            f"millcert: refusing to serve on {settings.host} without API tokens: anyone who reaches the port "
            "could read every report and submit work. Create one first (millcert token create --name NAME "
            "--tenant TENANT --scopes read,submit), or serve on 127.0.0.1."
        )
    config = PoolConfig(
        settings.data_dir,
        settings.workers,
        settings.queue_size,
        settings.job_timeout_s,
        job_memory_bytes=settings.job_memory_bytes,
        tenant_jobs=settings.tenant_jobs,
        min_free_bytes=settings.min_free_bytes,
        retention_s=settings.retention_days * 86400.0,
        dask_scheduler=settings.dask_scheduler,
        database_url=settings.database_url,
        dead_after_s=settings.dispatcher_dead_after_s,
        nominal_cache_dir=settings.nominal_cache_dir,
    )
    pool = WorkerPool(config, store)
    readers = ReaderPool(
        ReaderConfig(settings.readers, settings.read_memory_bytes, settings.read_timeout_s, 4 * settings.queue_size)
    )
    readers.start()
    pool.start()
    app.state.store, app.state.pool, app.state.readers, app.state.settings = store, pool, readers, settings
    try:
        yield
    finally:
        readers.stop()
        pool.stop()


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def create_app() -> FastAPI:
    settings = get_settings()
    app = FastAPI(
        title="millcert",
        version=__version__,
        summary="Certify free-form milling toolpaths against the exact test part of Thiebaut, Lartigue & Duc (1999), "
        "or against your own STEP model.",
        description="Deviations are signed distances to the exact B-rep faces: e > 0 is excess (material left), "
        "e < 0 a gouge. Errors are RFC 9457 problem+json; toolpath parse errors list line and column. "
        "With API tokens (`millcert token create`), every /v1 call needs `Authorization: Bearer <token>`, "
        "and a token reaches its tenant's reports only.",
        lifespan=lifespan,
        docs_url=None,  # served offline by api/routes/docs.py
        redoc_url=None,
        openapi_url="/openapi.json" if settings.docs else None,
    )
    app.add_exception_handler(MillcertError, problems.millcert_handler)
    app.add_exception_handler(RequestValidationError, problems.validation_handler)
    app.add_exception_handler(StarletteHTTPException, problems.http_handler)
    app.add_exception_handler(TaskFailed, problems.task_failed_handler)
    app.add_exception_handler(ReadFailed, problems.read_failed_handler)
    app.add_exception_handler(Exception, problems.unhandled_handler)
    for module in (ops, testpart, parts, toolpaths, reports, compare, batches, plans, pages):
        app.include_router(module.router)
    if settings.docs:
        app.include_router(docs.router)
        app.mount(docs.ASSETS, docs.assets(), name="docs-assets")
    app.mount("/static", StaticFiles(directory=Path(__file__).parent / "static"), name="static")
    app.add_middleware(
        BodyLimit,
        upload_bytes=settings.max_upload_bytes,
        body_bytes=settings.max_body_bytes,
        batch_bytes=settings.max_batch_bytes,
    )
    app.add_middleware(OpenModeGuard)  # inside SecurityHeaders: its refusal carries them too
    app.add_middleware(SecurityHeaders)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


def _openapi(app: FastAPI) -> dict:
    if app.openapi_schema:
        return app.openapi_schema
    schema = get_openapi(
        title=app.title, version=app.version, summary=app.summary, description=app.description, routes=app.routes
    )
    comps = schema.setdefault("components", {}).setdefault("schemas", {})
    for name, model in COMPONENTS.items():
        comps[name] = model.model_json_schema(ref_template="#/components/schemas/{model}")
    # every validation error is problem+json (FastAPI documents its own JSON shape)
    for path, ops_ in schema["paths"].items():
        for method, op in ops_.items():
            responses = op.setdefault("responses", {})
            if "422" in responses or op.get("parameters"):
                responses["422"] = {"description": "invalid parameter (problem+json)", **PROBLEM}
            if path.startswith(
                ("/v1/reports", "/v1/toolpaths", "/v1/probe-plans")
            ):  # what any call may meet (contract.md)
                responses.setdefault("401", {"description": "no valid API token", **PROBLEM})
                responses.setdefault("403", {"description": "the token lacks the scope", **PROBLEM})
                responses.setdefault("503", {"description": "busy, or the store unavailable", **PROBLEM})
                if method == "post":
                    responses.setdefault("413", {"description": "body over its limit", **PROBLEM})
                    responses.setdefault("429", {"description": "the tenant's share or rate used up", **PROBLEM})
                    responses.setdefault("507", {"description": "the store is full", **PROBLEM})
    for name in ("HTTPValidationError", "ValidationError"):
        comps.pop(name, None)
    app.openapi_schema = schema
    return schema
