"""Customer parts the service keeps: a folder each under `models/` in the data folder, holding
the STEP file as sent (`model.step`) and its record (`part.json`: cad.customer.PartRecord's
JSON), sealed in `state.json` with every file's SHA-256 like the probe plans: a file that does
not match is damaged (StorageError "damaged": 410), never served.

    models/<part id>/state.json, model.step, part.json

A part's id is the SHA-256 of its tenant and its bytes: the same file sent again by the same
tenant is the same part (its record is not made twice); another tenant's is another id, and
a tenant never sees another's part. The built-in test part is not stored: it is `testpart`."""

from __future__ import annotations

import hashlib
import json
import shutil
import time
import uuid
from pathlib import Path
from typing import Any

from service.errors import ParameterError, StorageError
from service.runtime.database import fault
from service.runtime.files import read_sealed, sealed, sha256_of, write_atomic
from service.runtime.storage import SWEEP_AGE_S, Store


def model_features(record: dict[str, Any]) -> list[str]:
    """The feature ids of a part's record (a record made before features were: from its names)."""
    if record.get("face_features"):
        return list(dict.fromkeys(record["face_features"]))
    return list(dict.fromkeys(f.split(":", 1)[0] if not f.startswith("face:") else "part" for f in record["face_ids"]))


def _valid(part_id: str) -> bool:
    return len(part_id) == 32 and all(c in "0123456789abcdef" for c in part_id)


class Parts:
    def __init__(self, store: Store):
        self.store = store
        self.root = store.root / "models"  # (parts/ holds the test part's downloads)

    def folder(self, part_id: str) -> Path:
        if not _valid(part_id):
            raise KeyError(part_id)
        return self.root / part_id

    def stage(self) -> Path:
        """A new folder for an upload (upload.bin) and its record (part.json, written by a
        reader), under a hidden name the start-up sweep removes if a killed process left it."""
        folder = self.root / f".new-{uuid.uuid4().hex}"
        try:
            folder.mkdir(parents=True)
        except OSError as exc:
            raise fault(exc, self.store.root) from exc
        return folder

    def create_staged(self, tenant: str, staged: Path) -> tuple[dict[str, Any], bool]:
        """The part of a staged folder (upload.bin, part.json) and whether it is new: its state
        written, then the folder renamed into place whole, or nothing; the same bytes sent
        again by the same tenant are the part made the first time (the stage removed)."""
        try:
            h = hashlib.sha256(tenant.encode() + b"\0")
            with open(staged / "upload.bin", "rb") as f:
                for chunk in iter(lambda: f.read(1 << 20), b""):
                    h.update(chunk)
            pid = h.hexdigest()[:32]
            existing = self.get(pid, tenant)
            if existing is not None:
                shutil.rmtree(staged, ignore_errors=True)
                return existing, False
            record = json.loads((staged / "part.json").read_bytes())
            record["id"] = pid
            write_atomic(staged / "part.json", json.dumps(record, indent=1).encode(), fsync_dir=False)
            (staged / "upload.bin").rename(staged / "model.step")
            doc = {
                "id": pid,
                "tenant": tenant,
                "created": time.time(),
                "name": record.get("name", ""),
                "bytes": (staged / "model.step").stat().st_size,
                "files": {n: sha256_of(staged / n) for n in ("model.step", "part.json")},
            }
            write_atomic(staged / "state.json", sealed(doc))
            target = self.folder(pid)
            try:
                staged.rename(target)
            except OSError:
                again = self.get(pid, tenant) if target.is_dir() else None
                if again is None:  # not the same part made at the same moment by another request
                    raise
                shutil.rmtree(staged, ignore_errors=True)
                return again, False
        except OSError as exc:
            shutil.rmtree(staged, ignore_errors=True)
            raise fault(exc, self.store.root) from exc
        return doc, True

    def sweep(self, settled_age_s: float = SWEEP_AGE_S) -> int:
        """At start-up: the stages and deletions a killed process left (older than a creation
        takes: another API process may be making one now) removed; their count."""
        if not self.root.is_dir():
            return 0
        settled, removed = time.time() - settled_age_s, 0
        for f in self.root.iterdir():
            try:
                if f.name.startswith((".new-", ".gone-")) and f.stat().st_mtime <= settled:
                    shutil.rmtree(f, ignore_errors=True)
                    removed += 1
            except FileNotFoundError:
                continue
        return removed

    def get(self, part_id: str, tenant: str | None = None) -> dict[str, Any] | None:
        """A part's state (None: no such part, or another tenant's)."""
        try:
            folder = self.folder(part_id)
        except KeyError:
            return None
        doc = read_sealed(folder / "state.json", self.store.root, "part")
        if doc is None:
            return None
        if tenant is not None and doc.get("tenant") != tenant:
            return None
        return doc

    def read(self, part_id: str, name: str, tenant: str | None = None) -> bytes:
        """A file of a part, its checksum verified (StorageError "damaged" when it does not match,
        KeyError when there is no such part)."""
        doc = self.get(part_id, tenant)
        if doc is None:
            raise KeyError(part_id)
        want = doc["files"].get(name)
        if want is None:
            raise KeyError(name)
        try:
            data = (self.folder(part_id) / name).read_bytes()
        except FileNotFoundError:
            data = b""
        except OSError as exc:
            raise fault(exc, self.store.root) from exc
        if hashlib.sha256(data).hexdigest() != want:
            raise StorageError("damaged", f"stored part damaged: its {name} is missing or changed")
        return data

    def record(self, part_id: str, tenant: str | None = None) -> dict[str, Any]:
        """A part's record (part.json), verified."""
        return dict(json.loads(self.read(part_id, "part.json", tenant)))

    def model(self, part_id: str, tenant: str | None = None) -> dict[str, Any] | None:
        """What a check needs of a part before it is built (service.check.admission reads it into
        a PartModel): its id, name, box, features and the SHA-256 of its STEP; None when there is
        no such part of the tenant's (StorageError "damaged" when its files do not match)."""
        doc = self.get(part_id, tenant)
        if doc is None:
            return None
        rec = self.record(part_id, tenant)
        return {"id": part_id, "name": rec["name"], "sha256": doc["files"]["model.step"], "box": rec["box"],
                "features": model_features(rec)}  # fmt: skip

    def model_file(self, part_id: str, sha256: str) -> Path:
        """The STEP file of a part a job is against; ParameterError when the part was deleted
        since, StorageError "damaged" when its file is no longer the one the job was admitted with."""
        doc = self.get(part_id)
        if doc is None:
            raise ParameterError("part", f"part {part_id} was deleted after this check was accepted")
        if doc["files"]["model.step"] != sha256:
            raise StorageError("damaged", f"stored part {part_id} damaged: its model.step changed")
        return self.folder(part_id) / "model.step"

    def listing(self, tenant: str | None = None) -> list[dict[str, Any]]:
        """The tenant's parts (every part with None), newest first; a damaged one is left out of
        the list (it answers 410 by itself)."""
        if not self.root.is_dir():
            return []
        docs = []
        for f in self.root.iterdir():
            try:
                doc = self.get(f.name, tenant) if _valid(f.name) else None
            except StorageError:
                continue
            if doc is not None:
                docs.append(doc)
        return sorted(docs, key=lambda d: -d["created"])

    def delete(self, part_id: str, tenant: str | None = None) -> bool:
        """The part removed (renamed aside first, so that a half-deleted folder is never read)."""
        if self.get(part_id, tenant) is None:
            return False
        gone = self.root / f".gone-{uuid.uuid4().hex}"
        try:
            self.folder(part_id).rename(gone)
        except FileNotFoundError:
            return False
        except OSError as exc:
            raise fault(exc, self.store.root) from exc
        shutil.rmtree(gone, ignore_errors=True)
        return True
