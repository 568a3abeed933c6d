"""The project's exceptions, in one tree (the core raises them; only api/ maps them to HTTP):

    MillcertError                      base of everything the project raises on purpose
    ├── ParseError                     a toolpath file is malformed: .issues lists
    │                                  (line, column, code, message), 1-based
    ├── ParameterError                 a parameter has a wrong value: .param names it
    ├── LimitError                     an input is over a limit (size, points, grid): .limit
    ├── GeometryError                  the part cannot be built (wraps cad.errors.CadError)
    ├── StorageError                   the data store cannot be written or read (disk full,
    │                                  read-only, I/O error): .kind is full | read-only | io
    └── BusyError                      no room for more work now (the queue, a tenant's share,
                                       a rate): .scope names which, .retry_after in seconds

Anything else that escapes is a bug: it is logged with its traceback under an error id
(`new_error_id`), and the client, or the failed job, is given the id, never the traceback.
"""

from __future__ import annotations

import secrets
from dataclasses import asdict, dataclass


def new_error_id() -> str:
    """A short random id that names one internal error in the log."""
    return secrets.token_hex(6)


class MillcertError(Exception):
    """Base of the project's errors."""


@dataclass(frozen=True)
class ParseIssue:
    line: int
    column: int
    code: str
    message: str

    def as_dict(self) -> dict:
        return asdict(self)

    def __str__(self) -> str:
        return f"line {self.line}, column {self.column}: {self.message} [{self.code}]"


class ParseError(MillcertError, ValueError):
    def __init__(self, issues: list[ParseIssue], fmt: str = "toolpath"):
        self.issues = list(issues)
        self.format = fmt
        first = self.issues[0] if self.issues else None
        more = f" (and {len(self.issues) - 1} more)" if len(self.issues) > 1 else ""
        super().__init__(f"{fmt}: {first}{more}" if first else f"{fmt}: unreadable")

    def __reduce__(self) -> tuple[type, tuple]:  # whole across a process pipe (a worker's error to the service)
        return (type(self), (self.issues, self.format))


class ParameterError(MillcertError, ValueError):
    def __init__(self, param: str, message: str):
        self.param = param
        self.message = message
        super().__init__(f"{param}: {message}")

    def __reduce__(self) -> tuple[type, tuple]:
        return (type(self), (self.param, self.message))


class LimitError(MillcertError, ValueError):
    """.limit names the limit; .line and .column, where a file meets it (None: the whole input)."""

    def __init__(self, limit: str, message: str, line: int | None = None, column: int | None = None):
        self.limit = limit
        self.line, self.column = line, column
        super().__init__(message)

    def __reduce__(self) -> tuple[type, tuple]:
        return (type(self), (self.limit, str(self), self.line, self.column))


class GeometryError(MillcertError, ValueError):
    pass


class StorageError(MillcertError, OSError):
    """The store failed, not the request: `kind` is "full" (no space, over a quota),
    "read-only" or "io". The message names neither paths nor the underlying exception."""

    MESSAGES = {
        "full": "the data store is full",
        "read-only": "the data store cannot be written (read-only)",
        "io": "the data store cannot be read or written (I/O error)",
        "damaged": "a stored file is damaged",
    }

    def __init__(self, kind: str, message: str | None = None):
        self.kind = kind
        super().__init__(message or self.MESSAGES[kind])

    def __reduce__(self) -> tuple[type, tuple]:
        return (type(self), (self.kind, str(self)))


class BusyError(MillcertError):
    """Not now: `scope` is "queue" (the service's queue is full), "tenant" (the caller's
    share of it is used up) or "rate" (too many requests); retry after `retry_after` s."""

    def __init__(self, scope: str, message: str, retry_after: int = 5):
        self.scope = scope
        self.retry_after = retry_after
        super().__init__(message)

    def __reduce__(self) -> tuple[type, tuple]:
        return (type(self), (self.scope, str(self), self.retry_after))


class EngineError(MillcertError):
    """The engine computing a check's tiles failed, not the request: a Dask scheduler that
    cannot be reached or was lost (service.check.engines). A job ends failed with the reason;
    the service goes on."""
