"""Who is calling: the tenant and scopes of the request's token, the open caller while the
service has no token (loopback only, see api.cli), the web page's sign-in cookie and its CSRF
token, and the per-tenant request rate."""

from __future__ import annotations

import ipaddress
import json
import math
import secrets
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Receive, Scope, Send

from api.deps import SettingsDep, StoreDep
from service.errors import BusyError
from service.runtime import tokens
from service.runtime.storage import Store

SESSION_COOKIE = "millcert_session"  # a server-side session's secret: never the API token
CSRF_COOKIE = "millcert_csrf"
CSRF_FIELD = "csrf"
SAFE_METHODS = ("GET", "HEAD", "OPTIONS")


@dataclass(frozen=True)
class Caller:
    tenant: str
    scopes: frozenset[str]
    token: str | None = None  # the token's id; None in open mode

    @property
    def sees(self) -> str | None:
        """The tenant whose reports this caller reaches (None: every tenant's, for admin)."""
        return None if "admin" in self.scopes else self.tenant

    def may(self, scope: str) -> bool:
        return scope in self.scopes or "admin" in self.scopes


OPEN = Caller("", frozenset(tokens.SCOPES))


_CLOSED: dict[str, float] = {}  # data folder → when its first token was seen (closed for good)
_CHECKED: dict[str, float] = {}  # data folder → when the store was last asked
CLOSED_RECHECK_S = 1.0  # an open service sees its first token within this


def _closed(store: StoreDep) -> bool:
    key = str(store.root)
    if key in _CLOSED:
        return True
    now = time.monotonic()
    if now - _CHECKED.get(key, -1e9) > CLOSED_RECHECK_S:
        _CHECKED[key] = now
        if tokens.closed(store):
            _CLOSED[key] = now
    return key in _CLOSED


def _loopback(address: tuple | list | None) -> bool:
    if not address:
        return False
    try:
        return ipaddress.ip_address(str(address[0])).is_loopback
    except ValueError:
        return bool(address[0] == "localhost")


class OpenModeGuard:
    """While the service has no API token (open mode: anyone is every tenant), it answers only
    on loopback: a request that came in on another address of the host, or from another one,
    is refused — whatever server runs the app and whatever address it bound (the guard reads
    the connection's own addresses, not the settings)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or (_loopback(scope.get("server")) and _loopback(scope.get("client"))):
            await self.app(scope, receive, send)
            return
        store = getattr(scope["app"].state, "store", None) if "app" in scope else None
        if store is not None and await run_in_threadpool(_closed, store):
            await self.app(scope, receive, send)
            return
        body = json.dumps({
            "type": "urn:millcert:problem:open-mode", "title": "Forbidden", "status": 403,
            "detail": "this service has no API tokens, so it answers on loopback only: create one "
            "(millcert token create --name NAME --tenant TENANT --scopes read,submit) to serve other addresses",
        }).encode()  # fmt: skip
        headers = [(b"content-type", b"application/problem+json"), (b"content-length", str(len(body)).encode())]
        await send({"type": "http.response.start", "status": 403, "headers": headers})
        await send({"type": "http.response.body", "body": body})


async def caller_of(request: Request, store: StoreDep) -> Caller:
    """The caller of a request: its bearer token, or (for reading, and for the pages) the
    sign-in cookie; 401 without a valid one once the service has tokens. On the event loop:
    the store is asked (in a thread) only for a token."""
    if not _closed(store):
        return OPEN
    return await run_in_threadpool(_token_caller, request, store)


def _token_caller(request: Request, store: Store) -> Caller:
    auth = request.headers.get("authorization", "")
    secret = auth[7:].strip() if auth[:7].lower() == "bearer " else ""
    from_cookie = not secret and (request.method in SAFE_METHODS or not request.url.path.startswith("/v1"))
    tok = tokens.token_of(store, secret) if secret else None
    if from_cookie:
        session = _session(request, store)
        tok = session.token if session is not None else None
    if tok is None:
        raise StarletteHTTPException(
            401,
            "a valid API token is required: Authorization: Bearer <token> (millcert token create)",
            headers={"WWW-Authenticate": 'Bearer realm="millcert"'},
        )
    return Caller(tok.tenant, frozenset(tok.scopes), tok.id)


def _needs(scope: str) -> Callable[[Caller], Awaitable[Caller]]:
    async def dependency(caller: Annotated[Caller, Depends(caller_of)]) -> Caller:
        if not caller.may(scope):
            raise StarletteHTTPException(403, f"this token may not {scope} (its scopes: {', '.join(caller.scopes)})")
        return caller

    return dependency


Reader = Annotated[Caller, Depends(_needs("read"))]
Submitter = Annotated[Caller, Depends(_needs("submit"))]


async def rate_limited(request: Request, caller: Submitter, settings: SettingsDep) -> Caller:
    """The caller, within its tenant's rate: a token bucket of `rate_per_minute` submissions
    (bursts of as many) kept in the store, so that every API process of it counts the same."""
    if settings.rate_per_minute > 0:
        store: Store = request.app.state.store
        wait = await run_in_threadpool(store.take_rate, caller.tenant, settings.rate_per_minute)
        if wait > 0:
            raise BusyError(
                "rate", f"over {settings.rate_per_minute} submissions a minute", retry_after=max(1, math.ceil(wait))
            )
    return caller


Submission = Annotated[Caller, Depends(rate_limited)]


def _session(request: Request, store: Store) -> tokens.Session | None:
    """The page's session (its cookie's), asked of the store once per request (in a thread)."""
    if not hasattr(request.state, "session"):
        secret = request.cookies.get(SESSION_COOKIE, "")
        request.state.session = tokens.session_of(store, secret) if secret else None
    session: tokens.Session | None = request.state.session
    return session


def page_csrf(request: Request, store: Store) -> str:
    """The CSRF token of a page's forms, always one the server made: a signed-in page's is its
    session's (rotated with it at sign-in), another page's the cookie's when the server signed
    it, else a new signed one (a client cannot choose its own)."""
    session = _session(request, store)
    if session is not None:
        return session.csrf
    have = request.cookies.get(CSRF_COOKIE, "")
    return have if tokens.csrf_made_here(store, have) else tokens.new_csrf(store)


async def check_csrf(request: Request, store: Store, fields: dict[str, str]) -> None:
    """A form post must carry the CSRF token of the page it came from: its session's, or the
    server-signed one of its cookie (double-submit)."""
    sent = fields.get(CSRF_FIELD, "")

    def valid() -> bool:
        session = _session(request, store)
        if session is not None:
            return secrets.compare_digest(session.csrf, sent)
        cookie = request.cookies.get(CSRF_COOKIE, "")
        return bool(cookie) and secrets.compare_digest(cookie, sent) and tokens.csrf_made_here(store, cookie)

    if not sent or not await run_in_threadpool(valid):
        raise StarletteHTTPException(403, "the form has no valid CSRF token: reload the page and post it again")


def cookie_options(request: Request) -> dict:
    return {"httponly": True, "samesite": "strict", "secure": request.url.scheme == "https", "path": "/"}
