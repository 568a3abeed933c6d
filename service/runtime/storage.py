"""Stored reports: a database for the jobs' state — an embedded SQLite file by default (rollback
journal, safe across the service and its worker processes), or PostgreSQL
(`MILLCERT_DATABASE_URL=postgresql://…`, psycopg 3, its schema migrated by Alembic) for many
API processes on one store — and a folder per report for its files (upload, parsed toolpath,
report.json, result.npz, points.csv, map.png), on a directory they share.

What a user can rely on:
- **Nothing half-made.** A report's folder is written under a temporary name and renamed, then
  its row is inserted; if the row cannot be written the folder goes too. `sweep()` at start
  removes what a killed process left (temporary folders, folders without a row) and fails
  rows whose files are gone.
- **A terminal state is final.** `update` only changes a queued or running job: a late write
  (an orphan worker, a job cancelled meanwhile) changes nothing.
- **Damage is seen.** Every file is written atomically (temporary file, fsync, rename) and
  its SHA-256 recorded in the row; `verified` checks it on read, and a damaged report is
  marked `damaged` rather than served.
- **Faults are named, and pass.** A full disk, a read-only or failing data directory raises
  StorageError (full | read-only | io) without paths or exception text; every operation
  opens and closes its own connection, so the store works again once the fault is gone.
- **One owner per job, one run.** A job belongs to the dispatcher (an API process's pool) that
  queued it; a dispatcher beats every few seconds, and the queued jobs of one silent for
  `DEAD_AFTER_S` are adopted by another, its running ones failed with the reason. A worker
  starts a job only by claiming it (queued → running in one statement): two dispatchers that
  both hold a job never run it twice.
"""

from __future__ import annotations

import builtins
import errno
import hashlib
import io
import json
import logging
import os
import shutil
import sqlite3
import time
import uuid
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from service.errors import StorageError
from service.runtime.schema import version_4
from service.toolpath.model import Toolpath

log = logging.getLogger("millcert.storage")

SCHEMA_VERSION = 4
DEAD_AFTER_S = 30.0  # a dispatcher silent this long is gone: its jobs are another's
INTERRUPTED = "Interrupted"  # the title of a running job that adopt() failed: only it writes this
SWEEP_AGE_S = 600.0  # what a start-up sweep removes is at least this old (a creation takes less)
# version 1 had neither tenants, checksums, nor the cancelled and damaged states; version 2
# no batches; version 3 no owners
_COLUMNS_V1 = "id, created, updated, status, progress, stage, filename, request, verdict, summary, error"


def fault(exc: BaseException, root: Path | None = None) -> StorageError:
    """The StorageError an OSError or a SQLite error stands for (with `root`, an I/O error on
    a file system without free space is the full disk that it is: SQLite says "disk I/O
    error" when it cannot even make its shared-memory file)."""
    if isinstance(exc, StorageError):
        return exc
    if root is not None:
        try:
            if shutil.disk_usage(root).free < (1 << 20):
                return StorageError("full")
        except OSError:
            pass
    if isinstance(exc, OSError):
        if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            return StorageError("full")
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            return StorageError("read-only")
        return StorageError("io")
    text = str(exc).lower()
    if "full" in text or "no space" in text:
        return StorageError("full")
    if "readonly" in text or "read-only" in text:
        return StorageError("read-only")
    return StorageError("io")


@dataclass
class JobRecord:
    id: str
    created: float
    updated: float
    status: str
    progress: float
    stage: str
    filename: str
    request: dict
    verdict: str | None
    summary: dict | None
    error: dict | None
    tenant: str = ""
    files: dict | None = None
    bytes: int = 0


class _Postgres:
    """A psycopg connection behind the sqlite3 calls the store makes (`?` placeholders)."""

    def __init__(self, conn: Any):
        self.conn = conn

    def execute(self, sql: str, params: tuple | list = ()) -> Any:
        return self.conn.execute(sql.replace("?", "%s"), params)


class Store:
    def __init__(self, data_dir: Path, database_url: str | None = None):
        self.root = Path(data_dir)
        self.reports = self.root / "reports"
        self.url = database_url or ""
        self.postgres = self.url.startswith(("postgresql://", "postgres://"))
        if self.url and not self.postgres and not self.url.startswith("sqlite:///"):
            raise ValueError("database_url must be sqlite:///PATH or postgresql://…")
        self.db_path = (
            Path(self.url[len("sqlite:///") :]) if self.url.startswith("sqlite:///") else self.root / "millcert.sqlite3"
        )
        try:
            self.reports.mkdir(parents=True, exist_ok=True)
            if self.postgres:
                migrate_postgres(self.url)
            else:
                with self._db() as db:
                    _migrate(db)
        except (OSError, sqlite3.Error) as exc:
            raise fault(exc, self.root) from exc

    def _db(self) -> AbstractContextManager[Any]:
        """One connection per operation, always closed (a fault leaves no connection behind),
        in autocommit mode; database and OS errors come out as StorageError."""
        return self._pg() if self.postgres else self._sqlite()

    @contextmanager
    def _sqlite(self) -> Iterator[sqlite3.Connection]:
        try:
            db = sqlite3.connect(self.db_path, timeout=30, isolation_level=None)
        except sqlite3.Error as exc:
            raise fault(exc, self.root) from exc
        try:
            # a rollback journal, not WAL: a reader then needs no file of its own, so reads work
            # on a full disk and on a read-only one; writes are few (states, progress)
            if db.execute("PRAGMA journal_mode").fetchone()[0] != "delete":
                db.execute("PRAGMA journal_mode=DELETE")
            db.execute("PRAGMA synchronous=FULL")
            yield db
        except sqlite3.Error as exc:
            raise fault(exc, self.root) from exc
        finally:
            db.close()

    @contextmanager
    def _pg(self) -> Iterator[_Postgres]:
        import psycopg

        try:
            conn = psycopg.connect(self.url, autocommit=True, connect_timeout=10)
        except psycopg.Error as exc:
            raise fault(exc) from exc
        try:
            yield _Postgres(conn)
        except psycopg.Error as exc:
            raise fault(exc) from exc
        finally:
            conn.close()

    def folder(self, report_id: str) -> Path:
        # ids are generated here (uuid4 hex); never a path from a request
        if not (len(report_id) == 32 and all(c in "0123456789abcdef" for c in report_id)):
            raise KeyError(report_id)
        return self.reports / report_id

    # --- files -------------------------------------------------------------------------------

    def write_file(self, report_id: str, name: str, data: bytes) -> str:
        """Write one file of a report atomically; its SHA-256 (to record with `add_files`)."""
        write_atomic(self.folder(report_id) / name, data)
        return hashlib.sha256(data).hexdigest()

    def keep_file(self, report_id: str, name: str, written: Path) -> str:
        """A file of a report written whole elsewhere in its folder (too large for memory):
        synced, renamed to `name` (atomically), its SHA-256 (to record with `add_files`)."""
        with open(written, "rb") as f:
            os.fsync(f.fileno())
        target = self.folder(report_id) / name
        os.replace(written, target)
        _fsync_dir(target.parent)
        return _sha256(target)

    def add_files(self, report_id: str, digests: dict[str, str]) -> None:
        """Record the checksums of files written to a report's folder (any state); its
        retention counts from then (a report is not deleted while its files are made)."""
        folder = self.folder(report_id)
        with self._db() as db:
            row = db.execute("SELECT files FROM reports WHERE id = ?", (report_id,)).fetchone()
            if row is None:
                return
            files = {**json.loads(row[0]), **digests}
            size = sum((folder / n).stat().st_size for n in files if (folder / n).exists())
            db.execute(
                "UPDATE reports SET files = ?, bytes = ?, updated = ? WHERE id = ?",
                (json.dumps(files), size, time.time(), report_id),
            )

    def verified(self, rec: JobRecord, name: str) -> Path:
        """The path of a stored file whose content matches its recorded checksum; a missing or
        changed file marks the report damaged and raises StorageError("damaged")."""
        path = self.folder(rec.id) / name
        want = (rec.files or {}).get(name)
        try:
            ok = want is not None and _sha256(path) == want
        except FileNotFoundError:
            ok = False
        except OSError as exc:
            raise fault(exc) from exc
        if not ok:
            self.mark_damaged(rec.id, name)
            raise StorageError("damaged", f"stored report damaged: its {name} is missing or changed; submit it again")
        return path

    # --- rows --------------------------------------------------------------------------------

    def create(
        self, request: dict, filename: str, upload: bytes, path: Toolpath, tenant: str = "", owner: str = ""
    ) -> str:
        """A queued job: its folder (upload and parsed toolpath) and its row, or neither."""
        rid = uuid.uuid4().hex
        folder, tmp = self.folder(rid), self.reports / f".new-{rid}"
        try:
            tmp.mkdir()
            files = {"upload.bin": upload, "toolpath.npz": toolpath_bytes(path)}
            for name, data in files.items():
                write_atomic(tmp / name, data, fsync_dir=False)
            _fsync_dir(tmp)
            os.rename(tmp, folder)
            digests = {n: hashlib.sha256(d).hexdigest() for n, d in files.items()}
            now = time.time()
            with self._db() as db:
                db.execute(
                    "INSERT INTO reports (id, tenant, created, updated, status, filename, request, files, bytes, "
                    "owner) VALUES (?, ?, ?, ?, 'queued', ?, ?, ?, ?, ?)",
                    (
                        rid,
                        tenant,
                        now,
                        now,
                        filename[:200],
                        json.dumps(request),
                        json.dumps(digests),
                        sum(map(len, files.values())),
                        owner,
                    ),
                )
        except BaseException as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            shutil.rmtree(folder, ignore_errors=True)
            if isinstance(exc, OSError | sqlite3.Error):
                raise fault(exc, self.root) from exc
            raise
        return rid

    def claim(self, report_id: str) -> bool:
        """A queued job taken to run (queued → running in one statement): True for one caller
        only, however many hold the job."""
        now = time.time()
        with self._db() as db:
            cur = db.execute(
                "UPDATE reports SET status = 'running', progress = 0.01, stage = 'starting', updated = ? "
                "WHERE id = ? AND status = 'queued'",
                (now, report_id),
            )
            return bool(cur.rowcount == 1)

    def statuses(self, ids: builtins.list[str]) -> dict[str, str]:
        """The status of each of these jobs that still exists."""
        if not ids:
            return {}
        marks = ", ".join("?" * len(ids))
        with self._db() as db:
            rows = db.execute(f"SELECT id, status FROM reports WHERE id IN ({marks})", tuple(ids)).fetchall()
        return {r[0]: r[1] for r in rows}

    # --- dispatchers: owners of jobs ---------------------------------------------------------

    def beat(self, owner: str) -> None:
        """This dispatcher is alive now (and where: its host and process, so that a dispatcher
        on the same host can tell at once that it is gone)."""
        host, pid, started = process_identity()
        with self._db() as db:
            db.execute(
                "INSERT INTO dispatchers (id, seen, host, pid, started) VALUES (?, ?, ?, ?, ?) "
                "ON CONFLICT (id) DO UPDATE SET seen = excluded.seen",
                (owner, time.time(), host, pid, started),
            )

    def leave(self, owner: str) -> None:
        """This dispatcher stops: its jobs are another's at once."""
        with self._db() as db:
            db.execute("DELETE FROM dispatchers WHERE id = ?", (owner,))

    def adopt(self, owner: str, dead_after: float = DEAD_AFTER_S) -> builtins.list[tuple[str, str]]:
        """The jobs of dispatchers silent for `dead_after` s (or of none): the running ones fail
        (their worker went with their process), the queued ones become `owner`'s — (id, tenant)
        of those, oldest first. One statement each: two adopters never share a job. A
        dispatcher of this host whose process is gone is dead at once (a restarted service
        recovers its jobs without waiting)."""
        since = time.time() - dead_after
        with self._db() as db:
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
        with self._db() as db:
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

    def update(self, report_id: str, **fields: Any) -> bool:
        """Change a queued or running job; False (and nothing written) once it has ended."""
        cols, vals = [], []
        for k, v in fields.items():
            if k in ("summary", "error", "request"):
                v = None if v is None else json.dumps(v)
            cols.append(f"{k} = ?")
            vals.append(v)
        cols.append("updated = ?")
        vals.append(time.time())
        with self._db() as db:
            cur = db.execute(
                f"UPDATE reports SET {', '.join(cols)} WHERE id = ? AND status IN ('queued', 'running')",
                (*vals, report_id),
            )
            return bool(cur.rowcount == 1)

    def fail(self, report_id: str, title: str, detail: str, status: int = 500, **extra: Any) -> bool:
        error = {"type": "about:blank", "title": title, "status": status, "detail": detail, **extra}
        return self.update(report_id, status="failed", stage="failed", error=error)

    def cancel(self, report_id: str) -> bool:
        """A queued or running job cancelled; False when it had ended already."""
        error = {"type": "about:blank", "title": "Cancelled", "status": 409, "detail": "cancelled on request"}
        return self.update(report_id, status="cancelled", stage="cancelled", error=error)

    def mark_damaged(self, report_id: str, name: str) -> None:
        error = {
            "type": "about:blank",
            "title": "Stored report damaged",
            "status": 410,
            "detail": f"its stored {name} is missing or does not match its checksum; submit the toolpath again",
        }
        log.error("report %s: stored %s is damaged", report_id, name)
        with self._db() as db:
            db.execute(
                "UPDATE reports SET status = 'damaged', stage = 'damaged', error = ?, updated = ? "
                "WHERE id = ? AND status = 'done'",
                (json.dumps(error), time.time(), report_id),
            )

    def get(self, report_id: str, tenant: str | None = None) -> JobRecord | None:
        """The job, or None; with `tenant`, None too when another tenant owns it."""
        try:
            self.folder(report_id)
        except KeyError:
            return None
        with self._db() as db:
            row = db.execute(f"SELECT {_COLUMNS} FROM reports WHERE id = ?", (report_id,)).fetchone()
        rec = _record(row) if row else None
        if rec is not None and tenant is not None and rec.tenant != tenant:
            return None
        return rec

    def list(self, limit: int = 50, offset: int = 0, tenant: str | None = None) -> tuple[builtins.list[JobRecord], int]:
        where, args = ("WHERE tenant = ?", (tenant,)) if tenant is not None else ("", ())
        with self._db() as db:
            rows = db.execute(
                f"SELECT {_COLUMNS} FROM reports {where} ORDER BY created DESC LIMIT ? OFFSET ?",
                (*args, limit, offset),
            ).fetchall()
            total = db.execute(f"SELECT COUNT(*) FROM reports {where}", args).fetchone()[0]
        return [_record(r) for r in rows], total

    def changed_since(self, t: float) -> builtins.list[JobRecord]:
        """Jobs updated after time t (the notifier's one query for every follower)."""
        with self._db() as db:
            rows = db.execute(f"SELECT {_COLUMNS} FROM reports WHERE updated > ? ORDER BY updated", (t,)).fetchall()
        return [_record(r) for r in rows]

    def usage(self, tenant: str) -> tuple[int, int]:
        """(bytes stored, jobs queued or running) of a tenant."""
        with self._db() as db:
            size, active = db.execute(
                "SELECT COALESCE(SUM(bytes), 0), COALESCE(SUM(CASE WHEN status IN ('queued', 'running') THEN 1 "
                "ELSE 0 END), 0) FROM reports WHERE tenant = ?",
                (tenant,),
            ).fetchone()
        return int(size), int(active)

    def delete(self, report_id: str) -> None:
        """The row, then the folder (renamed first, so that a half-deleted folder is swept)."""
        with self._db() as db:
            db.execute("DELETE FROM reports WHERE id = ?", (report_id,))
        folder = self.folder(report_id)
        gone = self.reports / f".del-{report_id}"
        try:
            os.rename(folder, gone)
        except FileNotFoundError:
            return
        except OSError as exc:
            raise fault(exc) from exc
        shutil.rmtree(gone, ignore_errors=True)

    def expired(self, before: float) -> builtins.list[str]:
        """Jobs that ended before `before` (retention counts from the end: a long job is not
        deleted the moment it is done)."""
        with self._db() as db:
            rows = db.execute(
                "SELECT id FROM reports WHERE updated < ? AND status NOT IN ('queued', 'running')", (before,)
            ).fetchall()
        return [r[0] for r in rows]

    def sweep(self) -> dict[str, int]:
        """At start-up: remove what interrupted creations and deletions left, and the files a
        killed worker (or an orphaned merge task of the cluster) left half-written in the folder
        of a job that has since ended; fail the jobs whose folder is gone. The counts of each,
        also logged."""
        with self._db() as db:
            status = dict(db.execute("SELECT id, status FROM reports").fetchall())
        ids = set(status)
        removed = files = 0
        settled = time.time() - SWEEP_AGE_S  # younger: another API process may be making it now
        for entry in self.reports.iterdir():
            if entry.name.startswith((".new-", ".del-")) or (entry.is_dir() and entry.name not in ids):
                try:
                    if entry.stat().st_mtime > settled:
                        continue
                except FileNotFoundError:
                    continue
                shutil.rmtree(entry, ignore_errors=True)
                removed += 1
            elif entry.is_dir() and status.get(entry.name) not in ("queued", "running"):
                files += _remove_stale_temps(entry, settled)
        lost = [rid for rid in ids if not (self.reports / rid).is_dir()]
        for rid in lost:
            if not self.fail(rid, "Stored files lost", "the folder of this job was missing at start; submit it again"):
                self.mark_damaged(rid, "folder")  # a report that had ended
        if removed or lost or files:
            log.warning(
                "sweep: removed %d leftover folders and %d half-written files, %d jobs had lost their files",
                removed, files, len(lost),
            )  # fmt: skip
        return {"removed": removed, "files": files, "lost": len(lost)}

    # --- batches -----------------------------------------------------------------------------

    def create_batch(self, name: str, request: dict, items: builtins.list[dict], tenant: str = "") -> str:
        """A batch: its shared parameters and its items ({name, report} or {name, problem}),
        fixed once made; the state of each item is its report's."""
        bid = uuid.uuid4().hex
        with self._db() as db:
            db.execute(
                "INSERT INTO batches (id, tenant, created, name, request, items) VALUES (?, ?, ?, ?, ?, ?)",
                (bid, tenant, time.time(), name[:200], json.dumps(request), json.dumps(items)),
            )
        return bid

    def get_batch(self, batch_id: str, tenant: str | None = None) -> dict | None:
        """The batch (id, tenant, created, name, request, items), or None (another tenant's too)."""
        try:
            self.folder(batch_id)  # the same shape of id
        except KeyError:
            return None
        with self._db() as db:
            row = db.execute(
                "SELECT id, tenant, created, name, request, items FROM batches WHERE id = ?", (batch_id,)
            ).fetchone()
        if row is None or (tenant is not None and row[1] != tenant):
            return None
        return _batch(row)

    def list_batches(
        self, limit: int = 50, offset: int = 0, tenant: str | None = None
    ) -> tuple[builtins.list[dict], int]:
        where, args = ("WHERE tenant = ?", (tenant,)) if tenant is not None else ("", ())
        with self._db() as db:
            rows = db.execute(
                f"SELECT id, tenant, created, name, request, items FROM batches {where} "
                "ORDER BY created DESC LIMIT ? OFFSET ?",
                (*args, limit, offset),
            ).fetchall()
            total = db.execute(f"SELECT COUNT(*) FROM batches {where}", args).fetchone()[0]
        return [_batch(r) for r in rows], total

    def delete_batch(self, batch_id: str) -> None:
        """The batch's row (its reports are deleted one by one, before)."""
        with self._db() as db:
            db.execute("DELETE FROM batches WHERE id = ?", (batch_id,))

    def expired_batches(self, before: float) -> builtins.list[str]:
        with self._db() as db:
            return [r[0] for r in db.execute("SELECT id FROM batches WHERE created < ?", (before,)).fetchall()]

    def probe(self, min_free_bytes: int = 0) -> None:
        """Raise StorageError unless the data directory can be written now: free space above
        `min_free_bytes`, a file written and synced, a database write."""
        try:
            if shutil.disk_usage(self.root).free < min_free_bytes:
                raise StorageError("full")
            write_atomic(self.root / ".probe", str(time.time()).encode(), fsync_dir=False)
        except OSError as exc:
            raise fault(exc) from exc
        with self._db() as db:
            db.execute(
                "INSERT INTO meta (key, value) VALUES ('probe', ?) "
                "ON CONFLICT (key) DO UPDATE SET value = excluded.value",
                (str(time.time()),),
            )


_COLUMNS = _COLUMNS_V1 + ", tenant, files, bytes"


def _migrate(db: sqlite3.Connection) -> None:
    if db.execute("PRAGMA user_version").fetchone()[0] >= SCHEMA_VERSION:
        return
    db.execute("BEGIN IMMEDIATE")  # one process migrates; the others wait, then see it done
    try:
        version = db.execute("PRAGMA user_version").fetchone()[0]
        if version >= SCHEMA_VERSION:
            db.execute("COMMIT")
            return
        old = (
            version < 2
            and db.execute("SELECT name FROM sqlite_master WHERE type = 'table' AND name = 'reports'").fetchone()
        )
        if old:  # version 1: rebuild the table (SQLite cannot change a CHECK constraint in place)
            db.execute("ALTER TABLE reports RENAME TO reports_v1")
            db.execute("DROP INDEX IF EXISTS reports_created")
        columns = {r[1] for r in db.execute("PRAGMA table_info(reports)")}
        if columns and "owner" not in columns:  # version 2 or 3 (before the index on owners)
            db.execute("ALTER TABLE reports ADD COLUMN owner TEXT NOT NULL DEFAULT ''")
        for statement in version_4("sqlite"):  # one by one: executescript would commit
            db.execute(statement)
        if old:
            db.execute(f"INSERT INTO reports ({_COLUMNS_V1}) SELECT {_COLUMNS_V1} FROM reports_v1")
            db.execute("DROP TABLE reports_v1")
        db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        db.execute("COMMIT")
    except BaseException:
        db.execute("ROLLBACK")
        raise


def _batch(row: tuple[Any, ...]) -> dict:
    bid, tenant, created, name, request, items = row
    return {
        "id": bid,
        "tenant": tenant,
        "created": created,
        "name": name,
        "request": json.loads(request),
        "items": json.loads(items),
    }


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


def migrate_postgres(url: str) -> None:
    """The PostgreSQL schema brought to the newest revision (Alembic, service/runtime/migrations;
    two processes starting at once take turns)."""
    from alembic import command
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(Path(__file__).parent / "migrations"))
    driver = "postgresql+psycopg://" + url.split("://", 1)[1]
    cfg.set_main_option("sqlalchemy.url", driver.replace("%", "%%"))  # configparser's escape
    try:
        command.upgrade(cfg, "head")
    except Exception as exc:  # noqa: BLE001 — a database that cannot be reached or migrated
        log.error("database migration failed: %s", exc)
        raise StorageError("io", "the database cannot be reached or migrated") from None


def _record(row: tuple[Any, ...]) -> JobRecord:
    rid, created, updated, status, progress, stage, filename, request, verdict, summary, error = row[:11]
    tenant, files, size = row[11:]
    return JobRecord(
        rid,
        created,
        updated,
        status,
        progress,
        stage,
        filename,
        json.loads(request),
        verdict,
        json.loads(summary) if summary else None,
        json.loads(error) if error else None,
        tenant,
        json.loads(files),
        size,
    )


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _remove_stale_temps(folder: Path, settled: float) -> int:
    """The hidden files of a report's folder older than `settled` (its writers' temporary
    names all start with a dot: nothing kept does); how many were removed."""
    n = 0
    for f in folder.iterdir():
        try:
            if f.name.startswith(".") and f.is_file() and f.stat().st_mtime <= settled:
                f.unlink()
                n += 1
        except FileNotFoundError:
            continue
    return n


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(path: Path, data: bytes, fsync_dir: bool = True) -> None:
    """The whole file or none: a temporary file beside it, synced, renamed over it."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if fsync_dir:
        _fsync_dir(path.parent)


def toolpath_bytes(path: Toolpath) -> bytes:
    buf = io.BytesIO()
    meta: dict[str, Any] = {
        "reference": path.reference,
        "tool_radius": path.tool_radius,
        "source_format": path.source_format,
        "source_units": path.source_units,
    }
    extra: dict[str, Any] = {}
    if path.tools is not None and path.tool is not None:
        meta["tools"] = [t.as_json() for t in path.tools]
        extra["tool"] = path.tool
    np.savez(
        buf,
        points=path.points,
        rapid=path.rapid,
        feed=path.feed,
        line=path.line,
        breaks=path.breaks,
        meta=np.array(json.dumps(meta)),
        **extra,
    )
    return buf.getvalue()


def load_toolpath(file: Path | BinaryIO) -> Toolpath:
    d = np.load(file)
    meta = json.loads(str(d["meta"]))
    if "tools" in meta:
        from service.toolpath.tools import tool_from_json

        meta["tools"] = [tool_from_json(t) for t in meta["tools"]]
        meta["tool"] = d["tool"]
    return Toolpath(d["points"], d["rapid"], d["feed"], d["line"], d["breaks"], **meta)
