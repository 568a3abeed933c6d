"""Batches for CI gates: many toolpaths checked with the same parameters, one report each, a
summary table and a JUnit XML result (service.check.junit).

A batch is one task of the pool: its worker checks the items one after the other (each is a
stored report of its own, queued until its turn, that can be read, followed and cancelled
alone); one report already takes every core through numba's threads, so a batch runs as fast in
one worker as in several and leaves the other workers to single reports. A toolpath the reader
refuses is an item with its problem, never a silent skip. The state of a batch is read from its
items' reports: nothing of it is stored twice.
"""

from __future__ import annotations

import csv
import io
import json
import zipfile
import zlib
from pathlib import Path, PurePosixPath
from typing import Any

from service.check.junit import SUMMARY_COLUMNS, Entry, junit_xml, summary_row
from service.csv_cells import text_cell
from service.errors import LimitError, ParameterError
from service.runtime.schema import ACTIVE
from service.runtime.storage import JobRecord, Store

ARCHIVE_TYPES = ("application/zip", "application/x-zip-compressed")


UNPACK_CHUNK = 1 << 20


def unpack_zip(
    archive_path: Path, folder: Path, max_files: int, max_bytes: int, max_file_bytes: int
) -> list[tuple[str, Path]]:
    """(name, stage) of the files of a zip archive, in its order, each streamed to
    `folder/item-k/upload.bin` a chunk at a time (one entry's bytes are never all in memory
    with the others'): folders, dot files and macOS resource forks left out; names are labels
    (the path inside the archive), never paths here. The sizes are checked as read, not as
    declared (a zip bomb declares small)."""
    try:
        archive = zipfile.ZipFile(archive_path)
        infos = archive.infolist()
    except (zipfile.BadZipFile, ValueError, OSError):
        raise ParameterError("file", "the body is not a zip archive") from None
    files: list[tuple[str, Path]] = []
    total = 0
    with archive:
        for info in infos:
            path = PurePosixPath(info.filename.replace("\\", "/"))
            if info.is_dir() or path.name.startswith(".") or "__MACOSX" in path.parts:
                continue
            if info.flag_bits & 0x1:
                raise ParameterError("file", f"{info.filename}: encrypted archive entries are not read")
            if len(files) >= max_files:
                raise LimitError("max_batch_files", f"the archive holds more than {max_files} toolpath files")
            stage = folder / f"item-{len(files)}"
            stage.mkdir()
            size = 0
            try:
                with archive.open(info) as f, open(stage / "upload.bin", "wb") as out:
                    while chunk := f.read(UNPACK_CHUNK):
                        size += len(chunk)
                        if size > max_file_bytes:
                            raise LimitError(
                                "max_upload_bytes", f"{info.filename} is over the limit of {max_file_bytes:,} bytes"
                            )
                        if total + size > max_bytes:
                            raise LimitError(
                                "max_batch_bytes", f"the archive's files are over {max_bytes:,} bytes unpacked"
                            )
                        out.write(chunk)
            except (zipfile.BadZipFile, zlib.error, NotImplementedError, EOFError, ValueError) as exc:
                raise ParameterError("file", f"{info.filename}: cannot be read from the archive ({exc})") from None
            total += size
            files.append((str(path)[:200], stage))
    if not files:
        raise ParameterError("file", "the archive holds no toolpath file")
    return files


def item_records(store: Store, batch: dict) -> list[tuple[dict, JobRecord | None]]:
    """Each item with its report's record (None for a refused toolpath, or a report deleted)."""
    return [(it, store.get(it["report"]) if it.get("report") else None) for it in batch["items"]]


def _status(item: dict, rec: JobRecord | None) -> str:
    if rec is not None:
        return rec.status
    return "refused" if item.get("problem") else "deleted"


def entries(store: Store, batch: dict, reports: bool = True) -> list[tuple[Entry, str]]:
    """(Entry, status) of each item: the report of a done item (without `reports`, only its
    row of the summary table, kept with its record), the problem of a refused or failed one (a
    report still running is an entry without either)."""
    out = []
    for item, rec in item_records(store, batch):
        status = _status(item, rec)
        report = problem = row = None
        seconds = 0.0
        kept = (rec.summary or {}).get("row") if rec is not None else None
        if rec is not None and rec.status == "done" and not reports and kept is not None:
            row = kept
        elif rec is not None and rec.status == "done":
            report = json.loads(store.verified(rec, "report.json").read_bytes())
            seconds = float(sum(report.get("timings", {}).values()))
        elif rec is not None and rec.status not in ACTIVE:
            problem = rec.error or {"title": rec.status, "detail": f"the check ended {rec.status}"}
        elif rec is None:
            problem = item.get("problem") or {"title": "Deleted", "detail": "its report was deleted"}
        out.append((Entry(item["name"], report, problem, seconds, item.get("report"), row), status))
    return out


def batch_view(store: Store, batch: dict) -> dict[str, Any]:
    """The batch as the API answers it: its state, counts, verdict (once every item has
    ended: certified only when every toolpath is), the summary table, its links."""
    rows = entries(store, batch, reports=False)
    counts: dict[str, int] = {}
    for _, status in rows:
        counts[status] = counts.get(status, 0) + 1
    active = counts.get("queued", 0) + counts.get("running", 0)
    done = active == 0
    verdict = None
    if done:
        certified = all(summary_row(e, s)["verdict"] == "certified" for e, s in rows)
        verdict = "certified" if certified else "not_certified"
    bid = batch["id"]
    return {
        "id": bid,
        "name": batch["name"],
        "created": batch["created"],
        "status": "done" if done else ("running" if counts.get("running") or len(rows) > active else "queued"),
        "progress": round((len(rows) - active) / len(rows), 4) if rows else 1.0,
        "verdict": verdict,
        "counts": counts,
        "parameters": batch["request"].get("parameters", {}),
        "items": [summary_row(e, status) for e, status in rows],
        "links": {
            "self": f"/v1/batches/{bid}",
            "junit": f"/v1/batches/{bid}/junit.xml",
            "summary": f"/v1/batches/{bid}/summary.csv",
        },
    }


def batch_junit(store: Store, batch: dict) -> str:
    name = f"millcert batch {batch['name'] or batch['id']}"
    return junit_xml(name, [e for e, _ in entries(store, batch)])


def summary_csv(view: dict[str, Any]) -> str:
    """The summary table as CSV (one row per toolpath)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SUMMARY_COLUMNS)
    for row in view["items"]:
        w.writerow(
            [
                text_cell(";".join(row[c]) if isinstance(row[c], list) else "" if row[c] is None else row[c])
                for c in SUMMARY_COLUMNS
            ]
        )
    return buf.getvalue()
