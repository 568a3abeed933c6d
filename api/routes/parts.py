"""Customer parts: a STEP model sent once, kept per tenant, described (its unit, box, faces by
kind, solids, validity, warnings) by a worker of the pool; the API process only streams the
file to a staged folder. The built-in test part is `testpart` (/v1/testpart)."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import JSONResponse, Response
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from api.auth import Reader, Submission, Submitter
from api.deps import PoolDep, SettingsDep, StoreDep
from api.schemas import PROBLEM
from api.settings import Settings
from api.tasks import TaskFailed, kept_or_made, made_by_worker
from api.uploads import body_to_file, form_to_file
from service.check.params import TESTPART
from service.errors import ParameterError, StorageError
from service.runtime.jobs import Task, WorkerPool
from service.runtime.parts import Parts
from service.runtime.storage import Store

router = APIRouter(prefix="/v1/parts", tags=["parts"])

PartId = Annotated[str, PathParam(pattern="^[0-9a-f]{32}$", description="part id")]
STEP_MEDIA = "application/step"
STEP_TYPES = (STEP_MEDIA, "model/step", "application/octet-stream", "application/p21", "text/plain", "")


def _parts(request: Request) -> Parts:
    return Parts(request.app.state.store)


def part_json(doc: dict[str, Any], record: dict[str, Any]) -> dict[str, Any]:
    """A part as the API answers it: its record, when it was added, its links."""
    base = f"/v1/parts/{doc['id']}"
    return {
        **{k: v for k, v in record.items() if k != "face_ids"},
        "id": doc["id"],
        "created": doc["created"],
        "bytes": doc["bytes"],
        "face_ids": record.get("face_ids", []),
        "links": {
            "self": base,
            "model": f"{base}/model.step",
            "stl": f"{base}/model.stl",
            "picture": f"{base}/picture.png",
        },  # fmt: skip
    }


@router.post(
    "",
    status_code=201,
    summary="Add a part: a STEP file (AP203, AP214, AP242) as the raw body or a multipart form's `file`",
    responses={200: {"description": "the same file was added before: that part"}, 413: PROBLEM, 422: PROBLEM},
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {
                STEP_MEDIA: {"schema": {"type": "string", "format": "binary"}},
                "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
                "multipart/form-data": {
                    "schema": {"type": "object", "properties": {"file": {"type": "string", "format": "binary"}}}
                },
            },
        }
    },
)
async def add_part(
    request: Request, settings: SettingsDep, pool: PoolDep, caller: Submission, name: str | None = None
) -> JSONResponse:
    parts = _parts(request)
    staged = await run_in_threadpool(parts.stage)
    try:
        ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
        limit = settings.max_upload_bytes
        if ctype == "multipart/form-data":
            filename, _fields, _size = await form_to_file(request, staged / "upload.bin", limit)
        elif ctype in STEP_TYPES:
            await body_to_file(request, staged / "upload.bin", limit)
            filename = "part.step"
        else:
            raise StarletteHTTPException(415, f"a part is a STEP file ({STEP_MEDIA}), not {ctype}")
        doc, new = await described(
            parts, pool, settings, staged, (name or filename or "part.step")[:200], caller.tenant
        )
    except BaseException:
        shutil.rmtree(staged, ignore_errors=True)
        raise
    record = await run_in_threadpool(parts.record, doc["id"], caller.tenant)
    return JSONResponse(
        part_json(doc, record), status_code=201 if new else 200, headers={"Location": f"/v1/parts/{doc['id']}"}
    )


async def described(
    parts: Parts, pool: WorkerPool, settings: Settings, staged: Path, label: str, tenant: str
) -> tuple[dict[str, Any], bool]:
    """The part of a staged upload (upload.bin) once a worker has described it: (its state,
    whether it is new). Raises the refusal of the file; the stage is the caller's to remove."""
    limits = {"max_bytes": settings.max_upload_bytes, "max_faces": settings.max_part_faces,
              "max_extent_mm": settings.max_part_extent_mm}  # fmt: skip
    task = Task("describe-part", staged.name, tenant, {"folder": str(staged), "name": label, "limits": limits})
    try:
        await made_by_worker(pool, settings, task, "part's description")
    except TaskFailed as exc:
        if exc.problem.get("status") != 500:  # out of time or memory, a store fault: said as it is
            raise
        # its worker died reading this file (OpenCascade's reader crashed on it): the file's
        raise ParameterError("file", "OpenCascade's STEP reader failed on this file (its process died)") from None
    return await run_in_threadpool(parts.create_staged, tenant, staged)


@router.get("", summary="The caller's parts, newest first")
def list_parts(request: Request, caller: Reader) -> dict[str, Any]:
    parts = _parts(request)
    items = []
    for doc in parts.listing(caller.sees):
        try:
            record = parts.record(doc["id"])
        except StorageError:
            continue
        items.append({k: v for k, v in part_json(doc, record).items() if k != "face_ids"})
    return {"items": items, "builtin": TESTPART}


async def model_of(store: Store, part: str | None, sees: str | None) -> dict[str, Any] | None:
    """What a check or a toolpath needs of the customer's part `part` names (Parts.model, and
    its file); None for the test part; a 404 when the caller has no such part."""
    if part in (None, TESTPART):
        return None
    parts = Parts(store)
    model = await run_in_threadpool(parts.model, part, sees)
    if model is None:
        raise StarletteHTTPException(404, f"no part {part[:40]!r}: give one of yours (GET /v1/parts) or {TESTPART}")
    return {**model, "file": str(parts.folder(part) / "model.step")}


def _doc(parts: Parts, part_id: str, tenant: str | None) -> dict[str, Any]:
    doc = parts.get(part_id, tenant)
    if doc is None:
        raise StarletteHTTPException(404, f"no part {part_id}")
    return doc


@router.get("/{part_id}", summary="A part: its unit, box, faces by kind and their ids", responses={404: PROBLEM})
def get_part(request: Request, part_id: PartId, caller: Reader) -> dict[str, Any]:
    parts = _parts(request)
    doc = _doc(parts, part_id, caller.sees)
    return part_json(doc, parts.record(part_id))


@router.get("/{part_id}/model.step", summary="The part's STEP file as it was sent", responses={404: PROBLEM})
def part_model(request: Request, part_id: PartId, caller: Reader) -> Response:
    parts = _parts(request)
    _doc(parts, part_id, caller.sees)
    data = parts.read(part_id, "model.step")
    return Response(
        data, media_type=STEP_MEDIA, headers={"Content-Disposition": f'attachment; filename="{part_id}.step"'}
    )


async def derived_file(request: Request, part_id: str, caller_sees: str | None, what: str, **args: float) -> bytes:
    """A download made of a part by a worker of the pool (its mesh, its picture), kept in the
    data folder under a key of the part's bytes and the arguments."""
    parts = _parts(request)
    doc = await run_in_threadpool(_doc, parts, part_id, caller_sees)
    sha = doc["files"]["model.step"]
    file = str(parts.folder(part_id) / "model.step")
    task = Task("customer-file", "", "", {"file": file, "sha256": sha, "what": what, "name": doc["name"], **args})
    pool, settings = request.app.state.pool, request.app.state.settings
    return await kept_or_made(pool, settings, {"sha256": sha, "what": what, **args}, task, what)


@router.get(
    "/{part_id}/model.stl",
    summary="The part as binary STL, meshed from its exact faces",
    response_class=Response,
    responses={200: {"content": {"model/stl": {}}}, 404: PROBLEM, 422: PROBLEM},
)
async def part_stl(
    request: Request,
    part_id: PartId,
    caller: Reader,
    tolerance: Annotated[float, Query(ge=0.001, le=5, description="chordal tolerance, mm")] = 0.01,
    angle: Annotated[float, Query(ge=1, le=90, description="angular tolerance, degrees")] = 5.0,
) -> Response:
    data = await derived_file(request, part_id, caller.sees, "stl", tolerance=float(tolerance), angle=float(angle))
    return Response(
        data, media_type="model/stl", headers={"Content-Disposition": f'attachment; filename="{part_id}.stl"'}
    )


@router.get(
    "/{part_id}/picture.png",
    summary="A render of the part (top and isometric views), faces coloured by feature",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}, 404: PROBLEM},
)
async def part_picture(request: Request, part_id: PartId, caller: Reader) -> Response:
    return Response(await derived_file(request, part_id, caller.sees, "picture"), media_type="image/png")


@router.delete("/{part_id}", status_code=204, summary="Delete a part", responses={404: PROBLEM})
def delete_part(request: Request, part_id: PartId, store: StoreDep, caller: Submitter) -> Response:
    if not Parts(store).delete(part_id, caller.sees):
        raise StarletteHTTPException(404, f"no part {part_id}")
    return Response(status_code=204)
