"""RFC 9457 problem details: the one place where the project's errors become HTTP answers."""

from __future__ import annotations

import json
import logging
from typing import Any

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from api.middleware import security_headers
from service.errors import (
    BusyError,
    GeometryError,
    LimitError,
    MillcertError,
    ParameterError,
    ParseError,
    ParseIssue,
    StorageError,
    new_error_id,
)
from service.toolpath.formats.registry import FIXED_BY

log = logging.getLogger("millcert.api")

MEDIA = "application/problem+json"
BASE = "urn:millcert:problem:"  # problem types: parse-error, invalid-parameter, limit, geometry, storage, busy, ...


def problem(
    status: int, title: str, detail: str, kind: str = "about:blank", headers: dict | None = None, **extra: Any
) -> JSONResponse:
    body = {
        "type": kind if kind == "about:blank" else BASE + kind,
        "title": title,
        "status": status,
        "detail": detail,
        **extra,
    }
    return JSONResponse(body, status_code=status, media_type=MEDIA, headers=headers)


def issue_json(issue: ParseIssue) -> dict[str, Any]:
    """A file's problem as the API tells it: line, column, code, message, and the request's
    parameter that fixes it where one does (`units` for a program without G20/G21)."""
    fixed_by = FIXED_BY.get(issue.code)
    return issue.as_dict() | ({"parameter": fixed_by} if fixed_by else {})


def from_error(exc: MillcertError) -> JSONResponse:
    if isinstance(exc, ParseError):
        return problem(
            422,
            "The toolpath file is not valid",
            str(exc),
            "parse-error",
            format=exc.format,
            errors=[issue_json(i) for i in exc.issues],
        )
    if isinstance(exc, LimitError):
        status = 413 if exc.limit in ("max_bytes", "max_upload_bytes") else 422
        where: dict[str, Any] = {} if exc.line is None else {"line": exc.line, "column": exc.column or 1}
        return problem(status, "Over a limit", str(exc), "limit", limit=exc.limit, **where)
    if isinstance(exc, ParameterError):
        return problem(422, "Invalid parameter", str(exc), "invalid-parameter", parameter=exc.param)
    if isinstance(exc, GeometryError):
        return problem(422, "The test part cannot be built", str(exc), "geometry")
    if isinstance(exc, StorageError):
        if exc.kind == "damaged":
            return problem(410, "Stored report damaged", str(exc), "stored-report-damaged")
        # full: 507 until space is freed; read-only or failing: 503 until the store recovers
        status = 507 if exc.kind == "full" else 503
        return problem(status, "Storage unavailable", str(exc), "storage", headers={"Retry-After": "30"})
    if isinstance(exc, BusyError):
        status = 503 if exc.scope == "queue" else 429
        title = "Busy" if exc.scope == "queue" else "Too many requests"
        return problem(status, title, str(exc), "busy", headers={"Retry-After": str(exc.retry_after)}, scope=exc.scope)
    return problem(422, "Invalid request", str(exc))


def problem_of(exc: MillcertError) -> dict[str, Any]:
    """The problem+json body an error answers with (a batch keeps it for its refused item)."""
    body: dict[str, Any] = json.loads(bytes(from_error(exc).body))
    return body


# the handlers take any Exception (Starlette's signature) and are registered for one class each


async def millcert_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, MillcertError)
    return from_error(exc)


async def validation_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = [
        {"location": list(e.get("loc", ())), "message": e.get("msg", ""), "type": e.get("type", "")}
        for e in exc.errors()
    ]
    first = errors[0] if errors else {"location": [], "message": "invalid"}
    where = ".".join(str(p) for p in first["location"])
    return problem(422, "Invalid parameter", f"{where}: {first['message']}", "invalid-parameter", errors=errors)


async def http_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    if request.scope.get("millcert.too_large"):  # the body limit stopped FastAPI's own reading
        limit = request.scope["millcert.too_large"]
        return problem(413, "Payload too large", f"the body is over the limit of {limit:,} bytes", "limit")
    if exc.status_code == 400 and exc.detail == "There was an error parsing the body":
        # FastAPI's answer to a body it cannot decode (JSON that is not UTF-8, broken
        # multipart): the request is wrong, like any other invalid body, so 422 with the type
        kind = request.headers.get("content-type", "(none)").split(";")[0]
        return problem(
            422,
            "Invalid parameter",
            f"body: cannot be read as {kind} (not UTF-8 text, or broken framing)",
            "invalid-parameter",
            errors=[{"location": ["body"], "message": f"cannot be read as {kind}", "type": "body_decode"}],
        )
    titles = {
        401: "Unauthorized",
        403: "Forbidden",
        404: "Not found",
        405: "Method not allowed",
        408: "Request timeout",
        409: "Conflict",
        413: "Payload too large",
        503: "Service unavailable",
    }
    headers = dict(getattr(exc, "headers", None) or {})
    if exc.status_code == 405:
        # every method of every route on this path (Starlette names only the first route's)

        methods = {
            m
            for route in request.app.routes
            for m in ("GET", "POST", "PUT", "PATCH", "DELETE", "HEAD")
            if route.matches({**request.scope, "method": m})[0] == Match.FULL
        }
        if methods:
            headers["Allow"] = ", ".join(sorted(methods))
    return problem(exc.status_code, titles.get(exc.status_code, "Error"), str(exc.detail), headers=headers or None)


async def unhandled_handler(request: Request, exc: Exception) -> JSONResponse:
    # a bug: the traceback goes to the log under an id, the client gets the id, never the
    # exception's text (it may carry paths and internals)
    if request.scope.get("millcert.too_large"):  # the body limit, met inside a parser
        limit, what = request.scope["millcert.too_large"], request.scope.get("millcert.limit_name", "max_body_bytes")
        return problem(
            413, "Payload too large", f"the body is over the limit of {limit:,} bytes ({what})", "limit", limit=what
        )
    eid = new_error_id()
    log.error("error %s: %s %s", eid, request.method, request.url.path, exc_info=exc)
    # answered outside the app's middleware (Starlette's ServerErrorMiddleware): its own headers
    headers = {k.decode(): v.decode() for k, v in security_headers()}
    return problem(
        500, "Internal error", f"the server failed; its log has the details under error id {eid}",
        headers=headers, error_id=eid,
    )  # fmt: skip


def task_failed(error: dict) -> JSONResponse:
    """A worker's task that ended without its result (it died, ran out of time or memory)."""
    status = int(error.get("status", 503))
    status = status if 400 <= status < 500 or status in (503, 507) else 503
    return problem(status, error.get("title", "Worker failed"), str(error.get("detail", "")))


async def task_failed_handler(request: Request, exc: Exception) -> JSONResponse:
    return task_failed(getattr(exc, "problem", {}))


async def read_failed_handler(request: Request, exc: Exception) -> JSONResponse:
    """A reader process failed on a file (a bug there): its log has the traceback under the id."""
    eid = getattr(exc, "error_id", new_error_id())
    return problem(
        500, "Internal error", f"the file could not be read; the server's log has the details under error id {eid}",
        error_id=eid,
    )  # fmt: skip
