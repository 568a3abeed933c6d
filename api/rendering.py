"""The web pages' templates and the rendering they share: every page carries the CSRF token
of its forms (and sets its cookie), the report page, a problem page."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fastapi import Request
from fastapi.responses import HTMLResponse
from fastapi.templating import Jinja2Templates

from api.auth import CSRF_COOKIE, cookie_options, page_csrf
from api.views import full_report, job_json, record
from service.check.statuses import MEANINGS, STATUSES
from service.runtime.plans import Plans
from service.runtime.storage import Store

TEMPLATES = Jinja2Templates(directory=str(Path(__file__).parent / "templates"))
VIEWER = Path(__file__).parent / "static" / "build" / "viewer.js"  # built from web/ by npm (make)


def render(request: Request, name: str, context: dict[str, Any], status: int = 200) -> HTMLResponse:
    token = page_csrf(request, request.app.state.store)
    context = {**context, "csrf": token, "signed_in": getattr(request.state, "session", None) is not None}
    resp = TEMPLATES.TemplateResponse(request, name, context, status_code=status)
    if request.cookies.get(CSRF_COOKIE) != token:
        resp.set_cookie(CSRF_COOKIE, token, **cookie_options(request))
    return resp


def report_page(request: Request, store: Store, report_id: str, tenant: str | None = None) -> HTMLResponse:
    rec = record(store, report_id, tenant)
    rep = full_report(store, rec) if rec.status == "done" else None
    plans = Plans(store).listing(report_id, tenant) if rep else []
    # the earlier reports it can be compared with (the page's "compare with" choice)
    others = [r for r in store.list(30, 0, tenant)[0] if r.id != rec.id and r.status == "done"] if rep else []
    context = {"rec": rec, "rep": rep, "job": job_json(rec), "plans": plans, "viewer": VIEWER.exists(),
               "statuses": STATUSES, "meanings": MEANINGS, "others": others}  # fmt: skip
    return render(request, "report.html", context)


def folder_report(rep: dict[str, Any], filename: str) -> str:
    """report.html of a command line's report folder: the report page without a server — its
    files beside it by their names, the stylesheet inside."""
    css = (Path(__file__).parent / "static" / "millcert.css").read_text()
    page = TEMPLATES.env.get_template("report_folder.html")
    return page.render(rep=rep, filename=filename, css=css, statuses=STATUSES, meanings=MEANINGS)


def problem_page(request: Request, body: dict, status: int) -> HTMLResponse:
    return render(request, "error.html", {"problem": body}, status)
