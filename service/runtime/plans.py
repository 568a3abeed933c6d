"""Stored probe plans and their measurements: a folder each under `plans/` in the data folder,
with its state in `state.json` (written atomically, as every file here), so that they survive
restarts like reports. A plan holds a copy of its report's toolpath and parameters: it stays
whole when the report is deleted. Its measurements are folders under its `measurements/`.
Every file's SHA-256 is kept in the state, and the state carries its own: a file or a state
that does not match is damaged (StorageError "damaged": 410), never served.

    plans/<plan id>/state.json, toolpath.npz, program.dmi, points.csv, plan.json
    plans/<plan id>/measurements/<id>/state.json, upload.bin, measurement.json, points.csv
"""

from __future__ import annotations

import hashlib
import shutil
import time
import uuid
from pathlib import Path
from typing import Any

from service.errors import StorageError
from service.runtime.database import fault
from service.runtime.files import read_sealed, sealed, unsealed, write_atomic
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
            digests = {name: hashlib.sha256(data).hexdigest() for name, data in files.items()}
            doc = {"id": new_id, "status": "queued", "created": now, "updated": now, "error": None,
                   **state, "files": digests}  # fmt: skip
            write_atomic(tmp / "state.json", sealed(doc))
            tmp.rename(target)
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            raise fault(exc, self.store.root) from exc
        return new_id

    def get(self, plan_id: str, measurement_id: str | None = None, tenant: str | None = None) -> dict | None:
        try:
            folder = self.folder(plan_id, measurement_id)
        except KeyError:
            return None
        doc = read_sealed(folder / "state.json", self.store.root, "measurement" if measurement_id else "plan")
        if doc is None:
            return None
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
            write_atomic(self.folder(plan_id, measurement_id) / "state.json", sealed(doc))
        except OSError as exc:
            raise fault(exc, self.store.root) from exc
        return True

    def write(self, plan_id: str, measurement_id: str | None, name: str, data: bytes) -> None:
        """A file of an item, and its checksum in the item's state (its worker alone writes both)."""
        folder = self.folder(plan_id, measurement_id)
        try:
            write_atomic(folder / name, data)
            doc = unsealed((folder / "state.json").read_bytes())
            doc.setdefault("files", {})[name] = hashlib.sha256(data).hexdigest()
            write_atomic(folder / "state.json", sealed(doc))
        except OSError as exc:
            raise fault(exc, self.store.root) from exc
        except (ValueError, TypeError, KeyError) as exc:
            raise StorageError("damaged", "stored plan damaged: its state cannot be read") from exc

    def read(self, plan_id: str, measurement_id: str | None, name: str) -> bytes:
        """A file of an item whose content matches its recorded checksum; StorageError "damaged"
        when it does not (or its record is missing), FileNotFoundError when it was never made."""
        doc = self.get(plan_id, measurement_id)
        if doc is None:
            raise FileNotFoundError(name)
        want = (doc.get("files") or {}).get(name)
        try:
            data = (self.folder(plan_id, measurement_id) / name).read_bytes()
        except FileNotFoundError:
            if want is None:
                raise
            data = b""
        except OSError as exc:
            raise fault(exc, self.store.root) from exc
        if want is None or hashlib.sha256(data).hexdigest() != want:
            what = "measurement" if measurement_id else "plan"
            raise StorageError("damaged", f"stored {what} damaged: its {name} is missing or changed")
        return data

    def listing(self, report_id: str, tenant: str | None = None) -> list[dict]:
        """The plans of a report, oldest first."""
        if not self.root.is_dir():
            return []
        docs = []
        for f in self.root.iterdir():
            try:
                doc = self.get(f.name, None, tenant) if _valid(f.name) else None
            except StorageError:
                continue  # one damaged plan is that plan's 410, not its report's list's
            if doc and doc.get("report_id") == report_id:
                docs.append(doc)
        return sorted(docs, key=lambda d: d["created"])
