"""Liveness and readiness."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from api import problems
from api.deps import PoolDep
from api.schemas import PROBLEM
from service import __version__

router = APIRouter(tags=["operations"])


@router.get("/healthz", summary="The service is alive")
def healthz() -> dict:
    return {"status": "ok", "version": __version__}


@router.get("/readyz", summary="The service can compute", responses={503: PROBLEM})
def readyz(pool: PoolDep) -> JSONResponse:
    if not pool.ready:
        return problems.problem(
            503, "Not ready", "the worker processes are still starting", headers={"Retry-After": "2"}
        )
    return JSONResponse({"status": "ready", "workers": len(pool.workers), "jobs": pool.busy()})
