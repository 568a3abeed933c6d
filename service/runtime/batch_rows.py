"""A store's batches: their rows (the shared parameters and the items, fixed once made); the
state of each item is its report's (service.runtime.batches)."""

from __future__ import annotations

import builtins
import json
import time
import uuid
from typing import Any

from service.runtime.database import Database
from service.runtime.files import report_folder_name


class BatchRows(Database):
    def create_batch(self, name: str, request: dict, items: builtins.list[dict], tenant: str = "") -> str:
        """A batch: its shared parameters and its items ({name, report} or {name, problem}),
        fixed once made; the state of each item is its report's."""
        bid = uuid.uuid4().hex
        with self.connect() as db:
            db.execute(
                "INSERT INTO batches (id, tenant, created, name, request, items) VALUES (?, ?, ?, ?, ?, ?)",
                (bid, tenant, time.time(), name[:200], json.dumps(request), json.dumps(items)),
            )
        return bid

    def get_batch(self, batch_id: str, tenant: str | None = None) -> dict | None:
        """The batch (id, tenant, created, name, request, items), or None (another tenant's too)."""
        try:
            report_folder_name(batch_id)  # the same shape of id
        except KeyError:
            return None
        with self.connect() as db:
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
        with self.connect() as db:
            rows = db.execute(
                f"SELECT id, tenant, created, name, request, items FROM batches {where} "
                "ORDER BY created DESC LIMIT ? OFFSET ?",
                (*args, limit, offset),
            ).fetchall()
            total = db.execute(f"SELECT COUNT(*) FROM batches {where}", args).fetchone()[0]
        return [_batch(r) for r in rows], total

    def delete_batch(self, batch_id: str) -> None:
        """The batch's row (its reports are deleted one by one, before)."""
        with self.connect() as db:
            db.execute("DELETE FROM batches WHERE id = ?", (batch_id,))

    def expired_batches(self, before: float) -> builtins.list[str]:
        with self.connect() as db:
            return [r[0] for r in db.execute("SELECT id FROM batches WHERE created < ?", (before,)).fetchall()]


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
