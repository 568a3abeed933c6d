"""Who is calling: the tenant and scopes of the request's token, the open caller while the
service has no token (loopback only, see api.cli), the web page's sign-in cookie and its CSRF
token, and the per-tenant request rate."""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from api.deps import SettingsDep, StoreDep
from service.errors import BusyError
from service.runtime import tokens
from service.runtime.storage import Store

TOKEN_COOKIE = "millcert_token"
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
    if from_cookie:
        secret = request.cookies.get(TOKEN_COOKIE, "")
    tok = tokens.token_of(store, secret) if secret else None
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


class RateLimiter:
    """A token bucket per tenant: `per_minute` submissions, bursts up to the same number."""

    def __init__(self, per_minute: int):
        self.per_minute = per_minute
        self._lock = threading.Lock()
        self._buckets: dict[str, tuple[float, float]] = {}  # tenant → (tokens, time)

    def take(self, tenant: str) -> None:
        if self.per_minute <= 0:
            return
        rate = self.per_minute / 60.0
        with self._lock:
            level, then = self._buckets.get(tenant, (float(self.per_minute), time.monotonic()))
            now = time.monotonic()
            level = min(float(self.per_minute), level + (now - then) * rate)
            if level < 1.0:
                self._buckets[tenant] = (level, now)
                wait = max(1, int((1.0 - level) / rate + 0.999))
                raise BusyError("rate", f"over {self.per_minute} submissions a minute", retry_after=wait)
            self._buckets[tenant] = (level - 1.0, now)


async def rate_limited(request: Request, caller: Submitter, settings: SettingsDep) -> Caller:
    limiter: RateLimiter | None = getattr(request.app.state, "rate_limiter", None)
    if limiter is None:
        limiter = request.app.state.rate_limiter = RateLimiter(settings.rate_per_minute)
    limiter.take(caller.tenant)
    return caller


Submission = Annotated[Caller, Depends(rate_limited)]


def csrf_token(request: Request) -> str:
    """The page's CSRF token: the cookie's, or a new one (set by `set_csrf_cookie`)."""
    have = request.cookies.get(CSRF_COOKIE, "")
    return have if 20 <= len(have) <= 100 else secrets.token_urlsafe(24)


def check_csrf(request: Request, fields: dict[str, str]) -> None:
    """A form post must carry the CSRF token of the page it came from (double-submit)."""
    cookie = request.cookies.get(CSRF_COOKIE, "")
    sent = fields.get(CSRF_FIELD, "")
    if not cookie or not secrets.compare_digest(cookie, sent):
        raise StarletteHTTPException(403, "the form has no valid CSRF token: reload the page and post it again")


def cookie_options(request: Request) -> dict:
    return {"httponly": True, "samesite": "strict", "secure": request.url.scheme == "https", "path": "/"}
