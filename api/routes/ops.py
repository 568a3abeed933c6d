"""Liveness and readiness. Both run on the event loop and read only what the dispatcher keeps
in memory: they answer while every worker and thread is busy."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from api import problems
from api.deps import PoolDep
from api.schemas import PROBLEM
from service import __version__

router = APIRouter(tags=["operations"])


@router.get("/healthz", summary="The service is alive")
async def healthz() -> dict:
    return {"status": "ok", "version": __version__}


@router.get("/readyz", summary="The service can compute and store", responses={503: PROBLEM})
async def readyz(pool: PoolDep) -> JSONResponse:
    if pool.storage_error is not None:
        return problems.problem(
            503, "Not ready", f"storage: {pool.storage_error}", "storage", headers={"Retry-After": "10"}
        )
    if not pool.ready:
        preparing = pool.preparing()
        return problems.problem(
            503, "Not ready", preparing_text(preparing), headers={"Retry-After": "2"}, preparing=preparing
        )
    return JSONResponse({"status": "ready", "workers": len(pool.workers), "jobs": pool.busy()})


def preparing_text(preparing: list[dict]) -> str:
    """What the workers are preparing, in a sentence (the slowest first: what the wait is for)."""
    if not preparing:
        return "the worker processes are starting"
    w = max(preparing, key=lambda p: p["since_start_s"])
    return f"preparing: {w['stage']} ({w['for_s']:.0f} s; started {w['since_start_s']:.0f} s ago)"
