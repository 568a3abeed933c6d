"""The project's exceptions, in one tree (the core raises them; only api/ maps them to HTTP):

    MillcertError                      base of everything the project raises on purpose
    ├── ParseError                     a toolpath file is malformed: .issues lists
    │                                  (line, column, code, message), 1-based
    ├── ParameterError                 a parameter has a wrong value: .param names it
    ├── LimitError                     an input is over a limit (size, points, grid): .limit
    └── GeometryError                  the part cannot be built (wraps cad.occ.CadError)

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


class ParameterError(MillcertError, ValueError):
    def __init__(self, param: str, message: str):
        self.param = param
        super().__init__(f"{param}: {message}")


class LimitError(MillcertError, ValueError):
    def __init__(self, limit: str, message: str):
        self.limit = limit
        super().__init__(message)


class GeometryError(MillcertError, ValueError):
    pass
