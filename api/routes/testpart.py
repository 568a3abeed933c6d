"""The test part: its feature map and its downloads (STEP, surface-model STEP, STL, picture),
each made once by a worker of the pool and kept in the data folder."""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Awaitable
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from api.schemas import PROBLEM
from api.settings import Settings
from api.tasks import kept_file, kept_or_made, key_of
from cad.layout import MAX_TOOL_RADIUS, MIN_TOOL_RADIUS
from service.runtime.jobs import Task, WorkerPool

router = APIRouter(prefix="/v1/testpart", tags=["test part"])
log = logging.getLogger("millcert.api")

ToolRadius = Annotated[
    float,
    Query(
        ge=MIN_TOOL_RADIUS,
        le=MAX_TOOL_RADIUS,
        description=f"ball-end tool radius R of the part, mm ({MIN_TOOL_RADIUS:g} to "
        f"{MAX_TOOL_RADIUS:g}: the features must fit the block)",
    ),
]


async def part_file(
    request: Request, what: str, tool_radius: float, tolerance: float = 0.01, angle: float = 5.0
) -> bytes:
    """A download of the test part: kept in the data folder, made once by a worker of the pool
    (the B-rep build and the mesh are heavy: the API process does neither)."""
    pool: WorkerPool = request.app.state.pool
    settings: Settings = request.app.state.settings
    args = {"what": what, "tool_radius": float(tool_radius), "tolerance": float(tolerance), "angle": float(angle)}
    return await kept_or_made(pool, settings, args, Task("part", "", "", args), "part")


_MAKING: set[asyncio.Task] = set()  # downloads asked for while the workers prepare (held: not collected)


async def part_file_if_ready(request: Request, what: str, tool_radius: float) -> bytes | None:
    """The download if it is kept or a worker is ready to make it; None while the workers are
    still preparing, and then it is made in the background for the next ask (a page answers at
    once on a cold start instead of waiting for the part and the kernels)."""
    pool: WorkerPool = request.app.state.pool
    if pool.ready:
        return await part_file(request, what, tool_radius)
    args = {"what": what, "tool_radius": float(tool_radius), "tolerance": 0.01, "angle": 5.0}
    data = await kept_file(request.app.state.settings, args)
    if data is None and pool.active(key_of(args)) is None:
        task = asyncio.create_task(_quietly(part_file(request, what, tool_radius)))
        _MAKING.add(task)
        task.add_done_callback(_MAKING.discard)
    return data


async def _quietly(making: Awaitable[bytes]) -> None:
    """A background download: its failure is the next ask's to report (it makes it again)."""
    try:
        await making
    except Exception as exc:  # noqa: BLE001 — nobody waits for it; logged, and asked again later
        log.info("the test part's download could not be made ahead: %s", exc)


def _download(data: bytes, media: str, name: str) -> Response:
    return Response(data, media_type=media, headers={"Content-Disposition": f'attachment; filename="{name}"'})


@router.get("", summary="Parameters, bounding box, features and faces of the test part", responses={422: PROBLEM})
async def testpart(request: Request, tool_radius: ToolRadius = 5.0) -> dict:
    fm = json.loads(await part_file(request, "feature_map", tool_radius))
    return {
        **fm,
        "downloads": {
            "step": f"/v1/testpart/model.step?tool_radius={tool_radius:g}",
            "stl": f"/v1/testpart/model.stl?tool_radius={tool_radius:g}",
            "surfaces_step": f"/v1/testpart/surfaces.step?tool_radius={tool_radius:g}",
            "picture": f"/v1/testpart/picture.png?tool_radius={tool_radius:g}",
        },
    }


@router.get(
    "/model.step",
    summary="The test part as STEP (AP214, mm, face names)",
    response_class=Response,
    responses={200: {"content": {"model/step": {}}}, 422: PROBLEM},
)
async def model_step(request: Request, tool_radius: ToolRadius = 5.0) -> Response:
    data = await part_file(request, "step", tool_radius)
    return _download(data, "model/step", f"millcert-testpart-R{tool_radius:g}.step")


@router.get(
    "/surfaces.step",
    summary="The surface-model variant as STEP (true gaps, overlap, missing face)",
    response_class=Response,
    responses={200: {"content": {"model/step": {}}}, 422: PROBLEM},
)
async def surfaces_step(request: Request, tool_radius: ToolRadius = 5.0) -> Response:
    data = await part_file(request, "surfaces_step", tool_radius)
    return _download(data, "model/step", f"millcert-testpart-surfaces-R{tool_radius:g}.step")


@router.get(
    "/model.stl",
    summary="The test part as binary STL (watertight)",
    response_class=Response,
    responses={200: {"content": {"model/stl": {}}}, 422: PROBLEM},
)
async def model_stl(
    request: Request,
    tool_radius: ToolRadius = 5.0,
    tolerance: Annotated[float, Query(ge=0.001, le=5, description="chordal tolerance, mm")] = 0.01,
    angle: Annotated[float, Query(ge=1, le=90, description="angular tolerance, degrees")] = 5.0,
) -> Response:
    data = await part_file(request, "stl", tool_radius, tolerance, angle)
    return _download(data, "model/stl", f"millcert-testpart-R{tool_radius:g}.stl")


@router.get(
    "/picture.png",
    summary="A render of the test part (top and isometric views)",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}, 422: PROBLEM},
)
async def picture(request: Request, tool_radius: ToolRadius = 5.0) -> Response:
    data = await part_file(request, "picture", tool_radius)
    return Response(data, media_type="image/png")
