"""The FastAPI application: the routers, the lifespan (store and worker pool), the error
handlers (every error as RFC 9457 problem+json) and the OpenAPI document."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from starlette.exceptions import HTTPException as StarletteHTTPException

from api import problems
from api.routes import ops, pages, reports, testpart, toolpaths
from api.schemas import COMPONENTS, PROBLEM
from api.settings import get_settings
from service import __version__
from service.errors import MillcertError
from service.runtime.jobs import PoolConfig, WorkerPool
from service.runtime.storage import Store


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    settings = get_settings()
    store = Store(settings.data_dir)
    pool = WorkerPool(
        PoolConfig(settings.data_dir, settings.workers, settings.queue_size, settings.job_timeout_s), store
    )
    pool.start()
    app.state.store, app.state.pool, app.state.settings = store, pool, settings
    try:
        yield
    finally:
        pool.stop()


def create_app() -> FastAPI:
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
    for module in (ops, testpart, toolpaths, reports, pages):
        app.include_router(module.router)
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
    for ops_ in schema["paths"].values():
        for op in ops_.values():
            if "422" in op.get("responses", {}) or op.get("parameters"):
                op.setdefault("responses", {})["422"] = {"description": "invalid parameter (problem+json)", **PROBLEM}
    for name in ("HTTPValidationError", "ValidationError"):
        comps.pop(name, None)
    app.openapi_schema = schema
    return schema
