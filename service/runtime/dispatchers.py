"""The dispatchers that own jobs (an API process's pool each): a dispatcher beats every few
seconds, and the queued jobs of one silent for DEAD_AFTER_S are adopted by another, its
running ones failed with the reason; on its own host a dispatcher whose process is gone is
dead at once."""

from __future__ import annotations

import builtins
import json
import os
import time
from pathlib import Path

from service.runtime.database import Database

DEAD_AFTER_S = 30.0  # a dispatcher silent this long is gone: its jobs are another's
INTERRUPTED = "Interrupted"  # the title of a running job that adopt() failed: only it writes this


class Dispatchers(Database):
    def beat(self, owner: str) -> None:
        """This dispatcher is alive now (and where: its host and process, so that a dispatcher
        on the same host can tell at once that it is gone)."""
        host, pid, started = process_identity()
        with self.connect() as db:
            db.execute(
                "INSERT INTO dispatchers (id, seen, host, pid, started) VALUES (?, ?, ?, ?, ?) "
                "ON CONFLICT (id) DO UPDATE SET seen = excluded.seen",
                (owner, time.time(), host, pid, started),
            )

    def leave(self, owner: str) -> None:
        """This dispatcher stops: its jobs are another's at once."""
        with self.connect() as db:
            db.execute("DELETE FROM dispatchers WHERE id = ?", (owner,))

    def adopt(self, owner: str, dead_after: float = DEAD_AFTER_S) -> builtins.list[tuple[str, str]]:
        """The jobs of dispatchers silent for `dead_after` s (or of none): the running ones fail
        (their worker went with their process), the queued ones become `owner`'s — (id, tenant)
        of those, oldest first. One statement each: two adopters never share a job. A
        dispatcher of this host whose process is gone is dead at once (a restarted service
        recovers its jobs without waiting)."""
        since = time.time() - dead_after
        with self.connect() as db:
            rows = db.execute("SELECT id, seen, host, pid, started FROM dispatchers").fetchall()
        alive = [r[0] for r in rows if r[1] >= since and not _gone_here(r[2], r[3], r[4])] or [""]
        marks = ", ".join("?" * len(alive))
        problem = json.dumps(
            {
                "type": "about:blank",
                "title": INTERRUPTED,
                "status": 500,
                "detail": "the service stopped while this job was running; submit it again",
            }
        )
        pick = f"SELECT id FROM reports WHERE status = ? AND owner <> ? AND owner NOT IN ({marks})"
        lock = " FOR UPDATE SKIP LOCKED" if self.postgres else ""
        with self.connect() as db:
            db.execute(
                f"UPDATE reports SET status = 'failed', stage = 'failed', error = ?, updated = ? "
                f"WHERE id IN ({pick}{lock})",
                (problem, time.time(), "running", owner, *alive),
            )
            rows = db.execute(
                f"UPDATE reports SET owner = ? WHERE id IN ({pick}{lock}) RETURNING id, tenant, created",
                (owner, "queued", owner, *alive),
            ).fetchall()
        return [(r[0], r[1]) for r in sorted(rows, key=lambda r: r[2])]


def process_identity() -> tuple[str, int, str]:
    """(host, pid, start) of this process: the host with its boot (a pid is another process after a
    reboot), the start time the kernel keeps (a pid reused is another process)."""
    import socket

    try:
        boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        boot = ""
    return f"{socket.gethostname()}/{boot}", os.getpid(), _started(os.getpid())


def _started(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return ""


def _gone_here(host: str, pid: int, started: str) -> bool:
    """A dispatcher of this host whose process is no longer running (known only on Linux)."""
    me = process_identity()[0]
    if host != me or not pid or not started or not Path("/proc/self/stat").exists():
        return False
    return _started(pid) != started
