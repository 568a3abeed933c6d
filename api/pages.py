"""The web pages' templates and the rendering they share (the report page, a problem page)."""

from __future__ import annotations

from pathlib import Path

from fastapi import Request
from fastapi.responses import HTMLResponse
from fastapi.templating import Jinja2Templates

from api.views import full_report, job_json, record
from service.runtime.storage import Store

TEMPLATES = Jinja2Templates(directory=str(Path(__file__).parent / "templates"))


def report_page(request: Request, store: Store, report_id: str) -> HTMLResponse:
    rec = record(store, report_id)
    rep = full_report(store, rec) if rec.status == "done" else None
    return TEMPLATES.TemplateResponse(request, "report.html", {"rec": rec, "rep": rep, "job": job_json(rec)})


def problem_page(request: Request, body: dict, status: int) -> HTMLResponse:
    return TEMPLATES.TemplateResponse(request, "error.html", {"problem": body}, status_code=status)
