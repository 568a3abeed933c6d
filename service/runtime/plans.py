"""Stored probe plans and their measurements: a folder each under `plans/` in the data folder,
with its state in `state.json` (written atomically, as every file here), so that they survive
restarts like reports. A plan holds a copy of its report's toolpath and parameters: it stays
whole when the report is deleted. Its measurements are folders under its `measurements/`.

    plans/<plan id>/state.json, toolpath.npz, program.dmi, points.csv, plan.json
    plans/<plan id>/measurements/<id>/state.json, upload.bin, measurement.json, points.csv
"""

from __future__ import annotations

import json
import shutil
import time
import uuid
from pathlib import Path
from typing import Any

from service.errors import StorageError
from service.runtime.database import fault
from service.runtime.files import write_atomic
from service.runtime.storage import Store

ACTIVE = ("queued", "running")


def _valid(item_id: str) -> bool:
    return len(item_id) == 32 and all(c in "0123456789abcdef" for c in item_id)


class Plans:
    def __init__(self, store: Store):
        self.store = store
        self.root = store.root / "plans"

    def folder(self, plan_id: str, measurement_id: str | None = None) -> Path:
        if not _valid(plan_id) or (measurement_id is not None and not _valid(measurement_id)):
            raise KeyError(plan_id)
        f = self.root / plan_id
        return f / "measurements" / measurement_id if measurement_id else f

    def create(self, state: dict[str, Any], files: dict[str, bytes], plan_id: str | None = None) -> str:
        """A new plan (or, with plan_id, a measurement of it): its files, then its state; a
        failure leaves nothing."""
        new_id = uuid.uuid4().hex
        target = self.folder(plan_id, new_id) if plan_id else self.folder(new_id)
        tmp = target.with_name(f".new-{new_id}")
        try:
            tmp.mkdir(parents=True)
            for name, data in files.items():
                write_atomic(tmp / name, data, fsync_dir=False)
            now = time.time()
            doc = {"id": new_id, "status": "queued", "created": now, "updated": now, "error": None, **state}
            write_atomic(tmp / "state.json", json.dumps(doc).encode())
            tmp.rename(target)
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            raise fault(exc, self.store.root) from exc
        return new_id

    def get(self, plan_id: str, measurement_id: str | None = None, tenant: str | None = None) -> dict | None:
        try:
            f = self.folder(plan_id, measurement_id)
            doc: dict = json.loads((f / "state.json").read_bytes())
        except (KeyError, FileNotFoundError, NotADirectoryError):
            return None
        except (OSError, ValueError) as exc:
            raise StorageError("damaged", "stored plan damaged: its state cannot be read") from exc
        if tenant is not None and doc.get("tenant") != tenant:
            return None
        return doc

    def update(self, plan_id: str, measurement_id: str | None = None, **fields: Any) -> bool:
        """Change a queued or running item; False (nothing written) once it has ended."""
        doc = self.get(plan_id, measurement_id)
        if doc is None or doc["status"] not in ACTIVE:
            return False
        doc.update(fields, updated=time.time())
        try:
            write_atomic(self.folder(plan_id, measurement_id) / "state.json", json.dumps(doc).encode())
        except OSError as exc:
            raise fault(exc, self.store.root) from exc
        return True

    def write(self, plan_id: str, measurement_id: str | None, name: str, data: bytes) -> None:
        try:
            write_atomic(self.folder(plan_id, measurement_id) / name, data)
        except OSError as exc:
            raise fault(exc, self.store.root) from exc

    def listing(self, report_id: str, tenant: str | None = None) -> list[dict]:
        """The plans of a report, oldest first."""
        if not self.root.is_dir():
            return []
        docs = []
        for f in self.root.iterdir():
            if _valid(f.name) and (doc := self.get(f.name, None, tenant)) and doc.get("report_id") == report_id:
                docs.append(doc)
        return sorted(docs, key=lambda d: d["created"])
