"""Waiting for work that a worker of the pool makes and keeps (a reference toolpath, a
download of the test part): one task per key, joined by whoever asks for the same key while
it runs, awaited without holding a thread, its error raised as the request's."""

from __future__ import annotations

import asyncio
import hashlib
import json

from starlette.concurrency import run_in_threadpool

from api.settings import Settings
from service.errors import BusyError, MillcertError
from service.runtime.jobs import Task, WorkerPool


class TaskFailed(Exception):
    """The worker could not make it: `problem` says why (status, detail)."""

    def __init__(self, problem: dict):
        self.problem = problem
        super().__init__(problem.get("detail", ""))


async def kept_or_made(pool: WorkerPool, settings: Settings, args: dict, task: Task, what: str) -> bytes:
    """A download kept in the data folder's parts/ under a key of `args` (and the version):
    read at once, or made first by a worker with `task` (its id replaced by the key)."""
    key = key_of(args)
    data = await kept_file(settings, args)
    if data is not None:
        return data
    await made_by_worker(pool, settings, Task(task.kind, key, task.tenant, task.payload), what)
    made: bytes = await run_in_threadpool((settings.data_dir / "parts" / key).read_bytes)
    return made


def key_of(args: dict) -> str:
    """The name a download of `args` is kept under (its parameters and the version)."""
    from service import __version__

    return hashlib.sha256(json.dumps({"v": __version__, **args}, sort_keys=True).encode()).hexdigest()[:24]


async def kept_file(settings: Settings, args: dict) -> bytes | None:
    """The download of `args` if it is kept already, else None (nothing is made)."""
    try:
        data: bytes = await run_in_threadpool((settings.data_dir / "parts" / key_of(args)).read_bytes)
        return data
    except FileNotFoundError:
        return None


async def made_by_worker(pool: WorkerPool, settings: Settings, task: Task, what: str) -> None:
    """Queue `task` in a reserved slot (or join the same key's), and wait for its end."""
    fut = pool.active(task.id)
    if fut is None:
        if pool.storage_error is not None:
            raise pool.storage_error
        fut = pool.submit(task, pool.reserve(task.tenant))
    try:
        error = await asyncio.wait_for(asyncio.shield(asyncio.wrap_future(fut)), settings.job_timeout_s + 30)
    except TimeoutError:
        raise BusyError("queue", f"the {what} is still being made: ask again shortly", retry_after=30) from None
    if error is not None:
        if isinstance(error.get("error"), MillcertError):
            raise error["error"]
        raise TaskFailed(error)
