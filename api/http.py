"""uvicorn's HTTP/1.1 protocol with the guards it lacks: a deadline for a request's headers
(from their first byte: a client trickling bytes does not extend it), an idle limit while a
body is read, and problem+json (not plain text) for a request h11 cannot parse (a broken
Content-Length, a malformed request line) and for a request past the connection cap."""

from __future__ import annotations

import asyncio
import json

import h11
from uvicorn.protocols.http import h11_impl
from uvicorn.protocols.http.flow_control import CLOSE_HEADER
from uvicorn.protocols.http.h11_impl import H11Protocol

from api.middleware import security_headers

_CAP_BODY = json.dumps(
    {
        "type": "urn:millcert:problem:busy",
        "title": "Busy",
        "status": 503,
        "detail": "the server holds as many connections as it takes (MILLCERT_MAX_CONNECTIONS): try again shortly",
        "scope": "connections",
    }
).encode()


async def _over_the_cap(scope, receive, send) -> None:  # type: ignore[no-untyped-def]
    """What uvicorn answers past its connection cap, as problem+json with Retry-After."""
    headers = [
        (b"content-type", b"application/problem+json"),
        (b"content-length", str(len(_CAP_BODY)).encode()),
        (b"retry-after", b"5"),
        CLOSE_HEADER,
        *security_headers(),
    ]
    await send({"type": "http.response.start", "status": 503, "headers": headers})
    await send({"type": "http.response.body", "body": _CAP_BODY, "more_body": False})


h11_impl.service_unavailable = _over_the_cap  # the name handle_events uses past the cap


class GuardedH11Protocol(H11Protocol):
    header_timeout_s = 10.0
    idle_timeout_s = 30.0

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._guard: asyncio.TimerHandle | None = None
        self._arm(self.header_timeout_s, "headers")

    def _disarm(self) -> None:
        if self._guard is not None:
            self._guard.cancel()
            self._guard = None

    def _arm(self, delay: float, what: str) -> None:
        self._disarm()
        self._guard = self.loop.call_later(delay, self._expire, what)

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        if self.transport.is_closing():
            self._disarm()
            return
        state = self.conn.their_state
        if state is h11.IDLE:  # headers still incomplete: the deadline runs from their first byte
            if self._guard is None:
                self._arm(self.header_timeout_s, "headers")
        elif state is h11.SEND_BODY:
            self._arm(self.idle_timeout_s, "body")
        else:
            self._disarm()

    def on_response_complete(self) -> None:
        self._disarm()
        super().on_response_complete()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def _expire(self, what: str) -> None:
        self._guard = None
        if self.transport.is_closing():
            return
        if what == "headers" and self.conn.their_state is h11.IDLE and self.conn.our_state is h11.IDLE:
            if self.cycle is None or self.cycle.response_complete:
                limit = self.header_timeout_s
                self._send_problem(408, "Request timeout", f"the request's headers took longer than {limit:g} s")
                return
        if what == "body" and self.conn.their_state is h11.SEND_BODY and self.cycle is not None:
            if not self.cycle.response_started:
                self._send_problem(408, "Request timeout", f"the body was silent for {self.idle_timeout_s:g} s")
                return
        self.transport.close()

    def send_400_response(self, msg: str) -> None:
        self._send_problem(400, "Bad request", f"the request is not valid HTTP/1.1: {msg}")

    def _send_problem(self, status: int, title: str, detail: str) -> None:
        body = json.dumps({"type": "about:blank", "title": title, "status": status, "detail": detail}).encode()
        headers = [
            (b"content-type", b"application/problem+json"),
            (b"content-length", str(len(body)).encode()),
            (b"connection", b"close"),
            *security_headers(),
        ]
        try:
            if self.conn.our_state is not h11.IDLE:
                raise h11.LocalProtocolError("a response was started")
            self.transport.write(self.conn.send(h11.Response(status_code=status, headers=headers, reason=title)))
            self.transport.write(self.conn.send(h11.Data(data=body)))
            self.transport.write(self.conn.send(h11.EndOfMessage()))
        except h11.LocalProtocolError:
            # h11 is in an error state (it could not parse the request): write the answer raw
            head = f"HTTP/1.1 {status} {title}\r\n".encode() + b"".join(k + b": " + v + b"\r\n" for k, v in headers)
            self.transport.write(head + b"\r\n" + body)
        self.transport.close()
