"""The dependencies of the routes, in one place: settings, the store, the worker pool, and the
limits every request is held to (built from the settings once)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Annotated

from fastapi import Depends, Request

from api.settings import Settings, get_settings
from service.check.params import CheckLimits
from service.runtime.jobs import WorkerPool
from service.runtime.readers import ReaderPool
from service.runtime.storage import Store
from service.toolpath.generate.params import GenerateLimits
from service.toolpath.model import Limits


@dataclass(frozen=True)
class AllLimits:
    """Every limit of the service, from the settings: the toolpath reader's, the check's and the
    generators'."""

    toolpath: Limits
    check: CheckLimits
    generate: GenerateLimits


@lru_cache(maxsize=4)
def limits_of(settings: Settings) -> AllLimits:
    return AllLimits(
        Limits(max_bytes=settings.max_upload_bytes, max_points=settings.max_toolpath_points),
        CheckLimits(
            max_grid_points=settings.max_grid_points,
            max_segments=settings.max_segments,
            max_cost=settings.max_job_cost,
            max_memory_bytes=settings.job_memory_bytes,
        ),
        GenerateLimits(
            max_cl_points=settings.max_generated_points,
            max_passes=settings.max_generated_passes,
            max_cc_samples=settings.max_generated_cc_samples,
        ),
    )


# async: FastAPI runs these on the event loop, not in the thread pool that a pile-up fills


async def settings_of() -> Settings:
    return get_settings()


async def get_store(request: Request) -> Store:
    store: Store = request.app.state.store
    return store


async def get_pool(request: Request) -> WorkerPool:
    pool: WorkerPool = request.app.state.pool
    return pool


async def get_readers(request: Request) -> ReaderPool:
    readers: ReaderPool = request.app.state.readers
    return readers


async def get_limits(settings: Annotated[Settings, Depends(settings_of)]) -> AllLimits:
    return limits_of(settings)


SettingsDep = Annotated[Settings, Depends(settings_of)]
StoreDep = Annotated[Store, Depends(get_store)]
PoolDep = Annotated[WorkerPool, Depends(get_pool)]
ReadersDep = Annotated[ReaderPool, Depends(get_readers)]
LimitsDep = Annotated[AllLimits, Depends(get_limits)]
