"""Reference toolpaths on the test part (the paper's techniques a and b), kept by their
parameters."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from api.deps import AllLimits, LimitsDep, SettingsDep
from api.schemas import PROBLEM, ToolpathBody
from api.settings import Settings
from service.toolpath.formats import registry
from service.toolpath.generate import ToolpathRequest, toolpath_file

router = APIRouter(prefix="/v1/toolpaths", tags=["toolpaths"])


def generate_file(req: ToolpathRequest, settings: Settings, limits: AllLimits) -> tuple[bytes, int]:
    """(file bytes, CL points), from the kept files when asked before."""
    return toolpath_file(
        req.generate_params(), req.format, req.part_tool_radius, settings.data_dir / "toolpaths", limits.generate
    )


def toolpath_response(req: ToolpathRequest, data: bytes, n: int) -> Response:
    fmt = registry.get(req.format)
    name = f"millcert-technique-{req.technique}-R{req.tool_radius:g}.{fmt.extension}"
    return Response(
        data,
        media_type=fmt.media_type,
        headers={"Content-Disposition": f'attachment; filename="{name}"', "X-Millcert-CL-Points": str(n)},
    )


@router.post(
    "",
    summary="A reference toolpath on the test part (technique a or b)",
    response_class=Response,
    responses={
        200: {"description": "the toolpath file", "content": {f.media_type: {} for f in registry.FORMATS.values()}},
        422: PROBLEM,
    },
)
async def create_toolpath(body: ToolpathBody, settings: SettingsDep, limits: LimitsDep) -> Response:
    """Generated on the exact faces and kept: the same parameters give the same file at once.
    The whole part takes some 30 s for technique a, a few for technique b."""
    req = ToolpathRequest(**body.model_dump())
    data, n = await run_in_threadpool(generate_file, req, settings, limits)
    return toolpath_response(req, data, n)
