"""Files written whole or not at all: a temporary name beside the file, synced, renamed over
it; their SHA-256; the temporary files a killed writer left behind."""

from __future__ import annotations

import hashlib
import json
import os
import uuid
from pathlib import Path
from typing import Any

from service.errors import StorageError


def sealed(doc: dict[str, Any]) -> bytes:
    """A state file's bytes: the state and the SHA-256 of its canonical JSON."""
    body = json.dumps(doc, sort_keys=True)
    return json.dumps({"state": doc, "sha256": hashlib.sha256(body.encode()).hexdigest()}).encode()


def unsealed(data: bytes) -> dict[str, Any]:
    """The state of a state file's bytes, or ValueError (TypeError, KeyError) when they are not
    what `sealed` wrote."""
    outer = json.loads(data)
    doc = outer["state"]
    if hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest() != outer["sha256"]:
        raise ValueError("the state file does not match its checksum")
    state: dict[str, Any] = doc
    return state


def read_sealed(path: Path, root: Path, what: str) -> dict[str, Any] | None:
    """The state in the sealed state file at `path` (None when there is none); StorageError
    "damaged" naming `what` when it is not what `sealed` wrote, the store's fault (of the store
    at `root`) when it cannot be read."""
    from service.runtime.database import fault

    try:
        data = path.read_bytes()
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:
        raise fault(exc, root) from exc
    try:
        return unsealed(data)
    except (ValueError, TypeError, KeyError) as exc:
        raise StorageError("damaged", f"stored {what} damaged: its state cannot be read") from exc


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def remove_stale_temps(folder: Path, settled: float) -> int:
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


def sync_folder(folder: Path) -> None:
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
        sync_folder(path.parent)


def report_folder_name(report_id: str) -> str:
    """A job's (or a batch's) id as the name of its folder: ids are made here (uuid4 hex),
    never a path from a request; KeyError for anything else."""
    if not (len(report_id) == 32 and all(c in "0123456789abcdef" for c in report_id)):
        raise KeyError(report_id)
    return report_id
