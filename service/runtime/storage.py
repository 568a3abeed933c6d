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
import hashlib
import json
import logging
import os
import shutil
import sqlite3
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from service.errors import BusyError, StorageError
from service.runtime.batch_rows import BatchRows
from service.runtime.database import fault
from service.runtime.dispatchers import Dispatchers
from service.runtime.files import remove_stale_temps, report_folder_name, sha256_of, sync_folder, write_atomic
from service.runtime.stored_toolpath import toolpath_bytes
from service.toolpath.model import Toolpath

log = logging.getLogger("millcert.storage")

SWEEP_AGE_S = 600.0  # what a start-up sweep removes is at least this old (a creation takes less)
_COLUMNS = (
    "id, created, updated, status, progress, stage, filename, request, verdict, summary, error, tenant, files, bytes"
)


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


def usage_of(db: Any, tenant: str) -> tuple[int, int]:
    """(bytes stored and reserved, jobs queued or running) of a tenant, on a connection."""
    size, active = db.execute(
        "SELECT COALESCE(SUM(bytes + reserved), 0), COALESCE(SUM(CASE WHEN status IN ('queued', 'running') "
        "THEN 1 ELSE 0 END), 0) FROM reports WHERE tenant = ?",
        (tenant,),
    ).fetchone()
    return int(size), int(active)


@dataclass(frozen=True)
class Admission:
    """What a job is admitted under: `reserve` bytes held of its tenant's quota for the files it
    will write (its report, maps, points), the tenant's `quota` (0: none) and share of the
    queue, `tenant_jobs` (0: none)."""

    reserve: int = 0
    quota: int = 0
    tenant_jobs: int = 0

    def check(self, db: Any, tenant: str, size: int) -> None:
        if not (self.quota or self.tenant_jobs):
            return
        used, active = usage_of(db, tenant)
        if self.quota and used + size + self.reserve > self.quota:
            raise StorageError("full", f"your storage quota of {self.quota:,} bytes is used: delete reports")
        if self.tenant_jobs and active >= self.tenant_jobs:
            raise BusyError("tenant", f"{self.tenant_jobs} jobs of yours are queued or running already", retry_after=10)


class Store(Dispatchers, BatchRows):
    """The jobs and their reports: a row each in the database, a folder each for their files."""

    def __init__(self, data_dir: Path, database_url: str | None = None):
        super().__init__(data_dir, database_url)
        self.reports = self.root / "reports"
        try:
            self.reports.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise fault(exc, self.root) from exc

    def folder(self, report_id: str) -> Path:
        return self.reports / report_folder_name(report_id)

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
        sync_folder(target.parent)
        return sha256_of(target)

    def add_files(self, report_id: str, digests: dict[str, str], complete: bool = False) -> None:
        """Record the checksums of files written to a report's folder (any state); its
        retention counts from then (a report is not deleted while its files are made). What they
        add to its bytes comes off its reservation (all of it once the report is `complete`)."""
        folder = self.folder(report_id)
        with self.connect() as db:
            row = db.execute("SELECT files, bytes, reserved FROM reports WHERE id = ?", (report_id,)).fetchone()
            if row is None:
                return
            files = {**json.loads(row[0]), **digests}
            size = sum((folder / n).stat().st_size for n in files if (folder / n).exists())
            reserved = 0 if complete else max(0, int(row[2]) - max(0, size - int(row[1])))
            db.execute(
                "UPDATE reports SET files = ?, bytes = ?, reserved = ?, updated = ? WHERE id = ?",
                (json.dumps(files), size, reserved, time.time(), report_id),
            )

    def verified(self, rec: JobRecord, name: str) -> Path:
        """The path of a stored file whose content matches its recorded checksum; a missing or
        changed file marks the report damaged and raises StorageError("damaged")."""
        path = self.folder(rec.id) / name
        want = (rec.files or {}).get(name)
        try:
            ok = want is not None and sha256_of(path) == want
        except FileNotFoundError:
            ok = False
        except OSError as exc:
            raise fault(exc) from exc
        if not ok:
            self.mark_damaged(rec.id, name)
            raise StorageError("damaged", f"stored report damaged: its {name} is missing or changed; submit it again")
        return path

    # --- rows --------------------------------------------------------------------------------

    def stage(self) -> Path:
        """A new folder for an upload and what is read of it (upload.bin, toolpath.npz), under a
        hidden name beside the reports: `create_staged` makes it a job's; the start-up sweep
        removes one that a killed process left."""
        folder = self.reports / f".new-{uuid.uuid4().hex}"
        try:
            folder.mkdir()
        except OSError as exc:
            raise fault(exc, self.root) from exc
        return folder

    def create(
        self, request: dict, filename: str, upload: bytes, path: Toolpath, tenant: str = "", owner: str = ""
    ) -> str:
        """A queued job of these bytes and their toolpath: its folder and its row, or neither."""
        staged = self.stage()
        try:
            write_atomic(staged / "upload.bin", upload, fsync_dir=False)
            write_atomic(staged / "toolpath.npz", toolpath_bytes(path), fsync_dir=False)
        except BaseException as exc:
            shutil.rmtree(staged, ignore_errors=True)
            if isinstance(exc, OSError):
                raise fault(exc, self.root) from exc
            raise
        return self.create_staged(request, filename, staged, tenant, owner)

    def create_staged(
        self,
        request: dict,
        filename: str,
        staged: Path,
        tenant: str = "",
        owner: str = "",
        admission: Admission | None = None,
    ) -> str:
        """A queued job of a staged folder (`stage`: its upload.bin and toolpath.npz, written
        elsewhere — a reader process): the folder renamed into place, then its row, or neither.
        With an `admission`, the job is admitted under its tenant's lock: its bytes and those it
        reserves for its files within the tenant's quota (else StorageError "full"), its tenant's
        jobs within their share (else BusyError): concurrent posts, through any API process,
        cannot overshoot."""
        rid = uuid.uuid4().hex
        folder = self.folder(rid)
        adm = admission or Admission()
        try:
            names = ("upload.bin", "toolpath.npz")
            digests = {n: sha256_of(staged / n) for n in names}
            size = sum((staged / n).stat().st_size for n in names)
            sync_folder(staged)
            now = time.time()
            with self.locked(f"tenant:{tenant}") as db:
                adm.check(db, tenant, size)
                os.rename(staged, folder)
                db.execute(
                    "INSERT INTO reports (id, tenant, created, updated, status, filename, request, files, bytes, "
                    "owner, reserved) VALUES (?, ?, ?, ?, 'queued', ?, ?, ?, ?, ?, ?)",
                    (rid, tenant, now, now, filename[:200], json.dumps(request), json.dumps(digests), size, owner,
                     adm.reserve),
                )  # fmt: skip
        except BaseException as exc:
            shutil.rmtree(staged, ignore_errors=True)
            shutil.rmtree(folder, ignore_errors=True)
            if isinstance(exc, OSError | sqlite3.Error):
                raise fault(exc, self.root) from exc
            raise
        return rid

    def claim(self, report_id: str) -> bool:
        """A queued job taken to run (queued → running in one statement): True for one caller
        only, however many hold the job."""
        now = time.time()
        with self.connect() as db:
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
        with self.connect() as db:
            rows = db.execute(f"SELECT id, status FROM reports WHERE id IN ({marks})", tuple(ids)).fetchall()
        return {r[0]: r[1] for r in rows}

    def update(self, report_id: str, **fields: Any) -> bool:
        """Change a queued or running job; False (and nothing written) once it has ended. A job
        that ends other than done gives back what it reserved of its tenant's quota."""
        if fields.get("status") not in (None, "queued", "running", "done"):
            fields = {**fields, "reserved": 0}
        cols, vals = [], []
        for k, v in fields.items():
            if k in ("summary", "error", "request"):
                v = None if v is None else json.dumps(v)
            cols.append(f"{k} = ?")
            vals.append(v)
        cols.append("updated = ?")
        vals.append(time.time())
        with self.connect() as db:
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
        with self.connect() as db:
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
        with self.connect() as db:
            row = db.execute(f"SELECT {_COLUMNS} FROM reports WHERE id = ?", (report_id,)).fetchone()
        rec = _record(row) if row else None
        if rec is not None and tenant is not None and rec.tenant != tenant:
            return None
        return rec

    def list(self, limit: int = 50, offset: int = 0, tenant: str | None = None) -> tuple[builtins.list[JobRecord], int]:
        where, args = ("WHERE tenant = ?", (tenant,)) if tenant is not None else ("", ())
        with self.connect() as db:
            rows = db.execute(
                f"SELECT {_COLUMNS} FROM reports {where} ORDER BY created DESC LIMIT ? OFFSET ?",
                (*args, limit, offset),
            ).fetchall()
            total = db.execute(f"SELECT COUNT(*) FROM reports {where}", args).fetchone()[0]
        return [_record(r) for r in rows], total

    def changed_since(self, t: float) -> builtins.list[JobRecord]:
        """Jobs updated after time t (the notifier's one query for every follower)."""
        with self.connect() as db:
            rows = db.execute(f"SELECT {_COLUMNS} FROM reports WHERE updated > ? ORDER BY updated", (t,)).fetchall()
        return [_record(r) for r in rows]

    def usage(self, tenant: str) -> tuple[int, int]:
        """(bytes stored and reserved, jobs queued or running) of a tenant."""
        with self.connect() as db:
            return usage_of(db, tenant)

    def take_rate(self, tenant: str, per_minute: int) -> float:
        """One submission of the tenant's token bucket (`per_minute`, bursts of as many), kept
        in the store for every API process of it: 0, or the seconds to wait for the next one."""
        rate = per_minute / 60.0
        with self.locked(f"rate:{tenant}") as db:
            row = db.execute("SELECT level, at FROM rates WHERE tenant = ?", (tenant,)).fetchone()
            now = time.time()
            level = float(per_minute) if row is None else min(float(per_minute), row[0] + (now - row[1]) * rate)
            wait = 0.0 if level >= 1.0 else (1.0 - level) / rate
            level = level - 1.0 if level >= 1.0 else level
            db.execute(
                "INSERT INTO rates (tenant, level, at) VALUES (?, ?, ?) "
                "ON CONFLICT (tenant) DO UPDATE SET level = excluded.level, at = excluded.at",
                (tenant, level, now),
            )
        return wait

    def delete(self, report_id: str) -> None:
        """The row, then the folder (renamed first, so that a half-deleted folder is swept)."""
        with self.connect() as db:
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
        with self.connect() as db:
            rows = db.execute(
                "SELECT id FROM reports WHERE updated < ? AND status NOT IN ('queued', 'running')", (before,)
            ).fetchall()
        return [r[0] for r in rows]

    def sweep(self) -> dict[str, int]:
        """At start-up: remove what interrupted creations and deletions left, and the files a
        killed worker (or an orphaned merge task of the cluster) left half-written in the folder
        of a job that has since ended; fail the jobs whose folder is gone. The counts of each,
        also logged."""
        with self.connect() as db:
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
                files += remove_stale_temps(entry, settled)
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

    def probe(self, min_free_bytes: int = 0) -> None:
        """Raise StorageError unless the data directory can be written now: free space above
        `min_free_bytes`, a file written and synced, a database write."""
        try:
            if shutil.disk_usage(self.root).free < min_free_bytes:
                raise StorageError("full")
            write_atomic(self.root / ".probe", str(time.time()).encode(), fsync_dir=False)
        except OSError as exc:
            raise fault(exc) from exc
        with self.connect() as db:
            db.execute(
                "INSERT INTO meta (key, value) VALUES ('probe', ?) "
                "ON CONFLICT (key) DO UPDATE SET value = excluded.value",
                (str(time.time()),),
            )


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
