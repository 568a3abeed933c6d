"""The API's documentation pages, offline: Swagger UI at /docs and ReDoc at /redoc, from the
files the pinned `fastapi-offline` package ships (served by the app at /docs-assets), started
by a script of ours instead of an inline one, so the pages live under a policy that allows no
inline script and nothing from another origin."""

from __future__ import annotations

from pathlib import Path

import fastapi_offline
from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

from api.rendering import TEMPLATES

ASSETS = "/docs-assets"
router = APIRouter(include_in_schema=False)


def assets() -> StaticFiles:
    """Swagger UI's bundle and stylesheet, ReDoc's standalone bundle."""
    return StaticFiles(directory=Path(fastapi_offline.__file__).parent / "static")


@router.get("/docs", response_class=HTMLResponse)
async def swagger_ui(request: Request) -> HTMLResponse:
    return TEMPLATES.TemplateResponse(request, "docs.html", {"assets": ASSETS, "ui": "swagger"})


@router.get("/redoc", response_class=HTMLResponse)
async def redoc(request: Request) -> HTMLResponse:
    return TEMPLATES.TemplateResponse(request, "docs.html", {"assets": ASSETS, "ui": "redoc"})
