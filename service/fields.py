"""Parameters described once. A dataclass field made by `param` carries its help text and its
bounds; from that one description come the checks of the core (`check_fields`, raising
ParameterError), the pydantic models of the API and the options of the command line
(api/params.py), so that a bound or a help text is never written twice."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from service.errors import ParameterError

BOUNDS = ("gt", "ge", "lt", "le")


def param(
    default: Any,
    help: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    cli: str | None = None,
) -> Any:
    """A dataclass field with its help and bounds (numbers only; None bounds are absent).
    `cli` names the command-line option when it is not the field's name in kebab case."""
    meta = {"help": help, "cli": cli, **{k: v for k, v in zip(BOUNDS, (gt, ge, lt, le), strict=True) if v is not None}}
    return dataclasses.field(default=default, metadata=meta)


def bounds(f: dataclasses.Field) -> dict[str, float]:
    return {k: f.metadata[k] for k in BOUNDS if k in f.metadata}


def check_fields(obj: Any) -> None:
    """Every number of the dataclass obj within its bounds and finite; None passes (absent)."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        b = bounds(f)
        if v is None or isinstance(v, bool) or not b:
            continue
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f.name, f"must be a finite number, got {v!r}")
        for k, lim in b.items():
            ok = {"gt": v > lim, "ge": v >= lim, "lt": v < lim, "le": v <= lim}[k]
            if not ok:
                word = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}[k]
                raise ParameterError(f.name, f"must be {word} {lim:g}, got {v!r}")
