"""Stored reports: an embedded SQLite database (WAL, safe across the service and its worker
processes) for the jobs' state, and a folder per report for the files (upload, parsed
toolpath, report.json, points.csv, map.png). Everything survives a restart; `recover()`
turns jobs that were running when the service stopped into failed ones, with the reason."""

from __future__ import annotations

import builtins
import json
import sqlite3
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from service.toolpath.model import Toolpath

SCHEMA = """
CREATE TABLE IF NOT EXISTS reports (
    id TEXT PRIMARY KEY,
    created REAL NOT NULL,
    updated REAL NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('queued', 'running', 'done', 'failed')),
    progress REAL NOT NULL DEFAULT 0,
    stage TEXT NOT NULL DEFAULT '',
    filename TEXT NOT NULL DEFAULT '',
    request TEXT NOT NULL,
    verdict TEXT,
    summary TEXT,
    error TEXT
);
CREATE INDEX IF NOT EXISTS reports_created ON reports (created);
"""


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


class Store:
    def __init__(self, data_dir: Path):
        self.root = Path(data_dir)
        self.root.mkdir(parents=True, exist_ok=True)
        (self.root / "reports").mkdir(exist_ok=True)
        self.db_path = self.root / "millcert.sqlite3"
        with self._db() as db:
            db.executescript(SCHEMA)

    def _db(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.db_path, timeout=30, isolation_level=None)
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=NORMAL")
        return db

    def folder(self, report_id: str) -> Path:
        # ids are generated here (uuid4 hex); never a path from a request
        if not (len(report_id) == 32 and all(c in "0123456789abcdef" for c in report_id)):
            raise KeyError(report_id)
        return self.root / "reports" / report_id

    def create(self, request: dict, filename: str, upload: bytes, path: Toolpath) -> str:
        rid = uuid.uuid4().hex
        folder = self.folder(rid)
        folder.mkdir()
        (folder / "upload.bin").write_bytes(upload)
        save_toolpath(path, folder / "toolpath.npz")
        now = time.time()
        with self._db() as db:
            db.execute(
                "INSERT INTO reports (id, created, updated, status, filename, request) "
                "VALUES (?, ?, ?, 'queued', ?, ?)",
                (rid, now, now, filename[:200], json.dumps(request)),
            )
        return rid

    def update(self, report_id: str, **fields: Any) -> None:
        cols = []
        vals = []
        for k, v in fields.items():
            if k in ("summary", "error", "request"):
                v = None if v is None else json.dumps(v)
            cols.append(f"{k} = ?")
            vals.append(v)
        cols.append("updated = ?")
        vals.append(time.time())
        with self._db() as db:
            db.execute(f"UPDATE reports SET {', '.join(cols)} WHERE id = ?", (*vals, report_id))

    def get(self, report_id: str) -> JobRecord | None:
        try:
            self.folder(report_id)
        except KeyError:
            return None
        with self._db() as db:
            row = db.execute("SELECT * FROM reports WHERE id = ?", (report_id,)).fetchone()
        return _record(row) if row else None

    def list(self, limit: int = 50, offset: int = 0) -> tuple[builtins.list[JobRecord], int]:
        with self._db() as db:
            rows = db.execute(
                "SELECT * FROM reports ORDER BY created DESC LIMIT ? OFFSET ?", (limit, offset)
            ).fetchall()
            total = db.execute("SELECT COUNT(*) FROM reports").fetchone()[0]
        return [_record(r) for r in rows], total

    def recover(self) -> builtins.list[str]:
        """At start-up: jobs left running were interrupted — they fail, with the reason;
        queued jobs are returned to be queued again."""
        problem = {
            "type": "about:blank",
            "title": "Interrupted",
            "status": 500,
            "detail": "the service stopped while this job was running; submit it again",
        }
        with self._db() as db:
            db.execute(
                "UPDATE reports SET status = 'failed', error = ?, updated = ? WHERE status = 'running'",
                (json.dumps(problem), time.time()),
            )
            rows = db.execute("SELECT id FROM reports WHERE status = 'queued' ORDER BY created").fetchall()
        return [r[0] for r in rows]


def _record(row: tuple[Any, ...]) -> JobRecord:
    rid, created, updated, status, progress, stage, filename, request, verdict, summary, error = row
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
    )


def save_toolpath(path: Toolpath, file: Path) -> None:
    np.savez(
        file,
        points=path.points,
        rapid=path.rapid,
        feed=path.feed,
        line=path.line,
        breaks=path.breaks,
        meta=np.array(
            json.dumps(
                {
                    "reference": path.reference,
                    "tool_radius": path.tool_radius,
                    "source_format": path.source_format,
                    "source_units": path.source_units,
                }
            )
        ),
    )


def load_toolpath(file: Path) -> Toolpath:
    d = np.load(file)
    meta = json.loads(str(d["meta"]))
    return Toolpath(d["points"], d["rapid"], d["feed"], d["line"], d["breaks"], **meta)
