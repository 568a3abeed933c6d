"""The test part: its feature map and its downloads (STEP, surface-model STEP, STL, picture)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any, TypeVar

from fastapi import APIRouter, Query
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from api.schemas import PROBLEM
from cad import catalog
from cad.testpart import MAX_TOOL_RADIUS, MIN_TOOL_RADIUS
from service.errors import ParameterError

router = APIRouter(prefix="/v1/testpart", tags=["test part"])
T = TypeVar("T")

ToolRadius = Annotated[
    float,
    Query(
        ge=MIN_TOOL_RADIUS,
        le=MAX_TOOL_RADIUS,
        description=f"ball-end tool radius R of the part, mm ({MIN_TOOL_RADIUS:g} to "
        f"{MAX_TOOL_RADIUS:g}: the features must fit the block)",
    ),
]


def _part_call(fn: Callable[..., T], *args: Any) -> T:
    try:
        return fn(*args)
    except catalog.CadError as exc:
        raise ParameterError("tool_radius", str(exc)) from None


def _download(data: bytes, media: str, name: str) -> Response:
    return Response(data, media_type=media, headers={"Content-Disposition": f'attachment; filename="{name}"'})


@router.get("", summary="Parameters, bounding box, features and faces of the test part", responses={422: PROBLEM})
async def testpart(tool_radius: ToolRadius = 5.0) -> dict:
    fm = await run_in_threadpool(_part_call, catalog.feature_map, float(tool_radius))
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
async def model_step(tool_radius: ToolRadius = 5.0) -> Response:
    data = await run_in_threadpool(_part_call, catalog.step, float(tool_radius))
    return _download(data, "model/step", f"millcert-testpart-R{tool_radius:g}.step")


@router.get(
    "/surfaces.step",
    summary="The surface-model variant as STEP (true gaps, overlap, missing face)",
    response_class=Response,
    responses={200: {"content": {"model/step": {}}}, 422: PROBLEM},
)
async def surfaces_step(tool_radius: ToolRadius = 5.0) -> Response:
    data = await run_in_threadpool(_part_call, catalog.surfaces_step, float(tool_radius))
    return _download(data, "model/step", f"millcert-testpart-surfaces-R{tool_radius:g}.step")


@router.get(
    "/model.stl",
    summary="The test part as binary STL (watertight)",
    response_class=Response,
    responses={200: {"content": {"model/stl": {}}}, 422: PROBLEM},
)
async def model_stl(
    tool_radius: ToolRadius = 5.0,
    tolerance: Annotated[float, Query(ge=0.001, le=5, description="chordal tolerance, mm")] = 0.01,
    angle: Annotated[float, Query(ge=1, le=90, description="angular tolerance, degrees")] = 5.0,
) -> Response:
    data = await run_in_threadpool(_part_call, catalog.stl, float(tool_radius), float(tolerance), float(angle))
    return _download(data, "model/stl", f"millcert-testpart-R{tool_radius:g}.stl")


@router.get(
    "/picture.png",
    summary="A render of the test part (top and isometric views)",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}, 422: PROBLEM},
)
async def picture(tool_radius: ToolRadius = 5.0) -> Response:
    data = await run_in_threadpool(_part_call, catalog.picture, float(tool_radius))
    return Response(data, media_type="image/png")
