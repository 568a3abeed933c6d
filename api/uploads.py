"""Reading a request's body or multipart form within the upload limit."""

from __future__ import annotations

from pathlib import Path

from fastapi import Request

from service.errors import LimitError, ParameterError

FORM_OVERHEAD = 64 * 1024  # bytes a multipart form may add around its file


async def read_body(request: Request, limit: int) -> bytes:
    """The raw body, or LimitError as soon as it is over `limit` bytes."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise LimitError("max_upload_bytes", f"the body has {int(declared):,} bytes, over the limit of {limit:,}")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise LimitError("max_upload_bytes", f"the body is over the limit of {limit:,} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


async def read_form(request: Request, limit: int) -> tuple[bytes, str, dict[str, str]]:
    """(file bytes, file name, the other fields) of a multipart form with one `file` part."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit + FORM_OVERHEAD:
        raise LimitError("max_upload_bytes", f"the upload is over the limit of {limit:,} bytes")
    try:
        form = await request.form(max_files=1, max_fields=32, max_part_size=limit)
    except Exception as exc:  # noqa: BLE001 — malformed multipart: the client's error
        if "size" in str(exc).lower():
            raise LimitError("max_upload_bytes", f"the upload is over the limit of {limit:,} bytes") from None
        raise ParameterError("file", f"malformed multipart form: {exc}") from None
    upload = form.get("file")
    if upload is None or isinstance(upload, str):
        raise ParameterError("file", "the form has no file part named 'file'")
    data = await upload.read()
    if len(data) > limit:
        raise LimitError("max_upload_bytes", f"the upload is over the limit of {limit:,} bytes")
    fields = {k: v for k, v in form.items() if k != "file" and isinstance(v, str)}
    name = Path(upload.filename or "").name[:200]  # a label only: never used as a path
    return data, name, fields
