"""RFC 7240 `Prefer` on the POSTs that start work (checks, probe plans, measurements).

A POST answers at once: 202 with the job's `Location`, its progress and events links. A
client that would rather wait says so with `Prefer: wait=N`: a small job (MILLCERT_SYNC_MAX_*)
is then waited for up to N seconds (at most MILLCERT_SYNC_TIMEOUT_S) and answered 201 with its
result. `respond-async` alone is the default said out loud. The preference applied is named
in `Preference-Applied`; one the server does not know, or a malformed one, is ignored, as the
RFC asks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Header

from api.settings import Settings

PreferHeader = Annotated[
    list[str] | None,
    Header(
        alias="Prefer",
        description="RFC 7240: `wait=N` waits up to N s for a small job and answers 201 with its result; "
        "without it (or with `respond-async`) the answer is 202 at once, with the job to follow",
        examples=["wait=60"],
    ),
]


@dataclass(frozen=True)
class Wait:
    seconds: float  # how long the job is waited for (0: not at all)
    applied: str | None  # the Preference-Applied value, if a preference was honoured

    def headers(self) -> dict[str, str]:
        return {"Vary": "Prefer", **({"Preference-Applied": self.applied} if self.applied else {})}


def preferences(values: list[str]) -> dict[str, str]:
    """The preferences of every Prefer header: name (lower case) → value ('' when it has none);
    a preference's parameters (after ';') are dropped, the first of a name counts."""
    out: dict[str, str] = {}
    for header in values:
        for item in header.split(","):
            name, _, value = item.split(";", 1)[0].strip().partition("=")
            name = name.strip().lower()
            if name and name not in out:
                out[name] = value.strip().strip('"')
    return out


def wait_of(prefer: list[str] | None, settings: Settings) -> Wait:
    """What the caller prefers (its Prefer headers): wait up to N s (capped by the sync
    timeout), or answer at once."""
    prefs = preferences(prefer or [])
    wait = prefs.get("wait", "")
    if wait.isdigit():
        seconds = min(float(wait), settings.sync_timeout_s)
        return Wait(seconds, f"wait={seconds:g}") if seconds > 0 else Wait(0.0, "respond-async")
    return Wait(0.0, "respond-async" if "respond-async" in prefs else None)
