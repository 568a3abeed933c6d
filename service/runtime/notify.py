"""One notifier for every follower of a job: the dispatcher reads the jobs that changed (one
query, whatever the number of followers) and hands each change to the event loops of the
followers of that job (server-sent events), without a poll per client."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from service.runtime.storage import JobRecord


class Notifier:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.polled_at = 0.0  # when the dispatcher last read the changes (time.time())
        self._followers: dict[str, set[tuple[asyncio.AbstractEventLoop, asyncio.Queue[JobRecord]]]] = {}

    @asynccontextmanager
    async def follow(self, report_id: str) -> AsyncIterator[asyncio.Queue[JobRecord]]:
        """A queue that receives every change of the job while the block runs."""
        entry = (asyncio.get_running_loop(), asyncio.Queue[JobRecord](maxsize=64))
        with self._lock:
            self._followers.setdefault(report_id, set()).add(entry)
        try:
            yield entry[1]
        finally:
            with self._lock:
                followers = self._followers.get(report_id)
                if followers is not None:
                    followers.discard(entry)
                    if not followers:
                        del self._followers[report_id]

    def followed(self) -> bool:
        with self._lock:
            return bool(self._followers)

    def publish(self, rec: JobRecord) -> None:
        """From any thread: hand `rec` to the followers of its job."""
        with self._lock:
            followers = list(self._followers.get(rec.id, ()))
        for loop, queue in followers:
            loop.call_soon_threadsafe(_offer, queue, rec)


def _offer(queue: asyncio.Queue[JobRecord], rec: JobRecord) -> None:
    """Newest state wins: a slow follower loses intermediate progress, never the end."""
    if queue.full():
        queue.get_nowait()
    queue.put_nowait(rec)
