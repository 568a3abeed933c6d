"""The JSON of stored jobs and reports as the API and the pages show them."""

from __future__ import annotations

import json
from typing import Any

from starlette.exceptions import HTTPException as StarletteHTTPException

from service.runtime.storage import JobRecord, Store


def job_json(rec: JobRecord) -> dict[str, Any]:
    out: dict[str, Any] = {
        "id": rec.id,
        "status": rec.status,
        "progress": rec.progress,
        "stage": rec.stage,
        "error": rec.error,
        "created": rec.created,
        "updated": rec.updated,
        "filename": rec.filename,
    }
    if rec.verdict:
        out["verdict"] = rec.verdict
    out["links"] = {
        "self": f"/v1/reports/{rec.id}",
        "events": f"/v1/reports/{rec.id}/events",
        "page": f"/reports/{rec.id}",
    }
    if rec.status in ("queued", "running"):
        out["links"]["cancel"] = f"/v1/reports/{rec.id}/cancel"
    else:
        out["links"]["junit"] = f"/v1/reports/{rec.id}/junit.xml"
    if rec.status == "done":
        out["links"].update(
            {
                "points": f"/v1/reports/{rec.id}/points.csv",
                "points_parquet": f"/v1/reports/{rec.id}/points.parquet",
                "map": f"/v1/reports/{rec.id}/map.png",
                "render": f"/v1/reports/{rec.id}/render.png",
                "render_features": f"/v1/reports/{rec.id}/render-features.png",
                "html": f"/v1/reports/{rec.id}/report.html",
                "certificate": f"/v1/reports/{rec.id}/certificate.pdf",
            }
        )
    return out


def full_report(store: Store, rec: JobRecord) -> dict[str, Any]:
    """The stored report of a done job, checked against its checksum (StorageError "damaged"
    when it does not match: the job is then marked damaged)."""
    rep: dict[str, Any] = json.loads(store.verified(rec, "report.json").read_bytes())
    rep.update(
        {
            "id": rec.id,
            "status": "done",
            "progress": 1.0,
            "error": None,
            "links": job_json(rec)["links"],
            "created": rec.created,
            "updated": rec.updated,
        }
    )
    return rep


def record(store: Store, report_id: str, tenant: str | None = None) -> JobRecord:
    """The job, if `tenant` (None: any) may see it; else 404, as for no job at all."""
    rec = store.get(report_id, tenant)
    if rec is None:
        raise StarletteHTTPException(404, f"no report {report_id}")
    return rec
