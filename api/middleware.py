"""Two guards around every request, as plain ASGI middleware (nothing of a request is read
before them):

- **BodyLimit** stops reading a body at its route's limit and answers 413: the upload limit
  (plus the room a multipart form adds) for the two upload routes, a small limit for every
  other body (JSON, forms, sign-in). A declared Content-Length over it is refused before a
  byte is read; a chunked body is cut off at the limit.
- **SecurityHeaders** adds a strict Content-Security-Policy (nothing but the service itself:
  no inline script, no framing), nosniff, no referrer, to every answer.
"""

from __future__ import annotations

import json

from starlette.types import ASGIApp, Message, Receive, Scope, Send

UPLOAD_PATHS = ("/v1/reports", "/form", "/v1/parts")
BATCH_PATHS = ("/v1/batches",)
FORM_OVERHEAD = 64 * 1024  # bytes a multipart form may add around its file

CSP = (
    "default-src 'none'; img-src 'self' data:; style-src 'self'; script-src 'self'; connect-src 'self'; "
    "form-action 'self'; frame-ancestors 'none'; base-uri 'none'"
)
# Swagger UI and ReDoc (served by the app, started by its own script) style their elements
# inline and ReDoc searches in a worker: nothing else differs, no script inline or from elsewhere
DOCS_CSP = (
    "default-src 'none'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; font-src 'self' data:; "
    "script-src 'self'; connect-src 'self'; worker-src blob:; form-action 'self'; frame-ancestors 'none'; "
    "base-uri 'none'"
)


class _TooLarge(Exception):
    pass


async def _send_413(send: Send, limit: int, what: str) -> None:
    body = json.dumps(
        {
            "type": "urn:millcert:problem:limit",
            "title": "Payload too large",
            "status": 413,
            "detail": f"the body is over the limit of {limit:,} bytes ({what})",
            "limit": what,
        }
    ).encode()
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [
                (b"content-type", b"application/problem+json"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class BodyLimit:
    def __init__(self, app: ASGIApp, upload_bytes: int, body_bytes: int, batch_bytes: int = 0) -> None:
        self.app = app
        self.upload_bytes = upload_bytes + FORM_OVERHEAD
        self.body_bytes = body_bytes
        self.batch_bytes = max(batch_bytes, upload_bytes) + FORM_OVERHEAD

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "OPTIONS"):
            await self.app(scope, receive, send)
            return
        path = scope["path"].rstrip("/")
        limit, what = (
            (self.upload_bytes, "max_upload_bytes")
            if path in UPLOAD_PATHS or path.endswith("/measurements") or path.endswith("/measure")
            else (self.batch_bytes, "max_batch_bytes")
            if path in BATCH_PATHS
            else (self.body_bytes, "max_body_bytes")
        )
        scope["millcert.limit_name"] = what
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await _send_413(send, limit, what)
            return
        seen = 0
        started = False

        async def limited_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    scope["millcert.too_large"] = limit  # for the handler of FastAPI's own body errors
                    raise _TooLarge()
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except _TooLarge:
            if not started:
                await _send_413(send, limit, what)


def security_headers(docs: bool = False) -> list[tuple[bytes, bytes]]:
    """The headers every answer carries, the app's and the protocol's own (408, 400, 503)."""
    return [
        (b"content-security-policy", (DOCS_CSP if docs else CSP).encode()),
        (b"x-content-type-options", b"nosniff"),
        (b"x-frame-options", b"DENY"),
        (b"referrer-policy", b"no-referrer"),
        (b"cross-origin-opener-policy", b"same-origin"),
    ]


class SecurityHeaders:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        docs = scope["path"] in ("/docs", "/redoc")

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": list(message.get("headers", [])) + security_headers(docs)}
            await send(message)

        await self.app(scope, receive, with_headers)
