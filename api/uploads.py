"""Reading a request's body or form within its limit: the body is read as a stream and cut
off at the limit (413); an upload is streamed to a file (a staged folder of the store, for a
reader process to read: service.runtime.readers), never held whole; a small form is parsed
from its bounded bytes."""

from __future__ import annotations

import shutil
from collections.abc import AsyncGenerator, Callable
from email.message import Message
from pathlib import Path
from typing import Any
from urllib.parse import parse_qsl

from fastapi import Request
from starlette.concurrency import run_in_threadpool
from starlette.formparsers import MultiPartException, MultiPartParser

from api.middleware import FORM_OVERHEAD
from service.errors import LimitError, ParameterError


def body_filename(request: Request) -> str:
    """The file's name a raw upload gives in its `Content-Disposition` header (RFC 6266:
    `attachment; filename="post.nc"`, or `filename*=UTF-8''…`), as a label: its last path
    segment, at most 200 characters; "" without one."""
    value = request.headers.get("content-disposition")
    if not value:
        return ""
    header = Message()
    header["content-disposition"] = value
    name = header.get_filename() or ""
    name = "".join(ch for ch in name if ch.isprintable())
    return Path(name.replace("\\", "/")).name[:200]  # a label only: never used as a path


async def read_body(request: Request, limit: int, what: str = "max_upload_bytes") -> bytes:
    """The raw body, or LimitError as soon as it is over `limit` bytes."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise LimitError(what, f"the body has {int(declared):,} bytes, over the limit of {limit:,}")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise LimitError(what, f"the body is over the limit of {limit:,} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


async def body_to_file(request: Request, target: Path, limit: int, what: str = "max_upload_bytes") -> int:
    """The raw body written to `target` as it comes; its size, or LimitError as soon as it is
    over `limit` bytes (the file left for the caller to remove)."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise LimitError(what, f"the body has {int(declared):,} bytes, over the limit of {limit:,} ({what})")
    size = 0
    with open(target, "wb") as f:
        async for chunk in request.stream():
            size += len(chunk)
            if size > limit:
                raise LimitError(what, f"the body is over the limit of {limit:,} bytes ({what})")
            f.write(chunk)
    return size


async def _form(request: Request, max_files: int) -> Any:
    """The multipart form of the request, its file parts spooled to temporary files as they come
    (the body's limit is the BodyLimit middleware's: met inside the parser, it is that limit)."""
    try:
        return await MultiPartParser(request.headers, request.stream(), max_files=max_files, max_fields=32).parse()
    except BaseException as exc:
        limit = request.scope.get("millcert.too_large")
        if limit is not None:
            what = request.scope.get("millcert.limit_name", "max_upload_bytes")
            raise LimitError(what, f"the body is over the limit of {limit:,} bytes ({what})") from None
        if isinstance(exc, MultiPartException):
            if "files" in str(exc).lower():
                raise LimitError("max_batch_files", f"the form has more than {max_files} files") from None
            raise ParameterError("file", f"malformed multipart form ({exc.message})") from None
        if isinstance(exc, Exception):  # whatever the parser trips on is the form's fault
            raise ParameterError("file", "malformed multipart form") from None
        raise


def _save(upload: Any, target: Path, limit: int) -> int:
    """An uploaded part copied to `target` (in a thread: it may be on disk); its size."""
    upload.file.seek(0)
    size = 0
    with open(target, "wb") as f:
        while chunk := upload.file.read(1 << 20):
            size += len(chunk)
            if size > limit:
                raise LimitError("max_upload_bytes", f"{upload.filename} is over the limit of {limit:,} bytes")
            f.write(chunk)
    return size


async def form_to_file(request: Request, target: Path, limit: int) -> tuple[str, dict[str, str], int]:
    """(file name, the other fields, its size) of a multipart form with one `file` part, the
    file written to `target`."""
    form = await _form(request, 1)
    try:
        upload = form.get("file")
        if upload is None or isinstance(upload, str):
            raise ParameterError("file", "the form has no file part named 'file'")
        size = await run_in_threadpool(_save, upload, target, limit)
        fields = {k: v for k, v in form.items() if k != "file" and isinstance(v, str)}
        return Path(upload.filename or "").name[:200], fields, size  # a label only: never used as a path
    finally:
        await form.close()


async def form_files_to(
    request: Request, stage: Callable[[], Path], limit: int, file_limit: int, max_files: int
) -> tuple[list[tuple[str, Path]], dict[str, str]]:
    """((name, folder) of every `file` part, each written to folder/upload.bin of a new
    `stage()`, the other fields) of a multipart form, its files within `limit` bytes together."""
    form = await _form(request, max_files)
    out: list[tuple[str, Path]] = []
    total = 0
    try:
        for key, value in form.multi_items():
            if key == "file" and not isinstance(value, str):
                folder = await run_in_threadpool(stage)
                out.append((Path(value.filename or f"file-{len(out) + 1}").name[:200], folder))
                total += await run_in_threadpool(_save, value, folder / "upload.bin", file_limit)
                if total > limit:
                    raise LimitError("max_batch_bytes", f"the files are over {limit:,} bytes together")
        if not out:
            raise ParameterError("file", "the form has no file part named 'file'")
        return out, {k: v for k, v in form.items() if k != "file" and isinstance(v, str)}
    except BaseException:
        for _, folder in out:
            shutil.rmtree(folder, ignore_errors=True)
        raise
    finally:
        await form.close()


async def read_form(request: Request, limit: int) -> tuple[bytes, str, dict[str, str]]:
    """(file bytes, file name, the other fields) of a multipart form with one `file` part."""
    body = await read_body(request, limit + FORM_OVERHEAD)

    async def stream() -> AsyncGenerator[bytes, None]:
        yield body

    try:
        form = await MultiPartParser(request.headers, stream(), max_files=1, max_fields=32, max_part_size=limit).parse()
    except MultiPartException as exc:
        if "size" in str(exc).lower():
            raise LimitError("max_upload_bytes", f"the upload is over the limit of {limit:,} bytes") from None
        raise ParameterError("file", f"malformed multipart form ({exc.message})") from None
    except Exception:  # noqa: BLE001 — whatever the parser trips on is the form's fault
        raise ParameterError("file", "malformed multipart form") from None
    upload = form.get("file")
    if upload is None or isinstance(upload, str):
        raise ParameterError("file", "the form has no file part named 'file'")
    data = await upload.read()
    if len(data) > limit:
        raise LimitError("max_upload_bytes", f"the upload is over the limit of {limit:,} bytes")
    fields = {k: v for k, v in form.items() if k != "file" and isinstance(v, str)}
    name = Path(upload.filename or "").name[:200]  # a label only: never used as a path
    return data, name, fields


async def read_files(request: Request, limit: int, max_files: int) -> tuple[list[tuple[str, bytes]], dict[str, str]]:
    """((name, bytes) of every `file` part, the other fields) of a multipart form, all its
    files within `limit` bytes together."""
    body = await read_body(request, limit + FORM_OVERHEAD, "max_batch_bytes")

    async def stream() -> AsyncGenerator[bytes, None]:
        yield body

    try:
        form = await MultiPartParser(
            request.headers, stream(), max_files=max_files, max_fields=32, max_part_size=limit
        ).parse()
    except MultiPartException as exc:
        text = str(exc).lower()
        if "size" in text:
            raise LimitError("max_batch_bytes", f"the upload is over the limit of {limit:,} bytes") from None
        if "files" in text:
            raise LimitError("max_batch_files", f"the form has more than {max_files} files") from None
        raise ParameterError("file", f"malformed multipart form ({exc.message})") from None
    except Exception:  # noqa: BLE001 — whatever the parser trips on is the form's fault
        raise ParameterError("file", "malformed multipart form") from None
    files: list[tuple[str, bytes]] = []
    for key, value in form.multi_items():
        if key == "file" and not isinstance(value, str):
            files.append((Path(value.filename or f"file-{len(files) + 1}").name[:200], await value.read()))
    if not files:
        raise ParameterError("file", "the form has no file part named 'file'")
    fields = {k: v for k, v in form.items() if k != "file" and isinstance(v, str)}
    return files, fields


async def read_fields(request: Request, limit: int) -> dict[str, str]:
    """The fields of a small form (urlencoded, or multipart without files), within `limit`."""
    body = await read_body(request, limit, "max_body_bytes")
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind == "multipart/form-data":

        async def stream() -> AsyncGenerator[bytes, None]:
            yield body

        try:
            form = await MultiPartParser(request.headers, stream(), max_files=0, max_fields=64).parse()
        except Exception:  # noqa: BLE001
            raise ParameterError("form", "malformed multipart form") from None
        return {k: v for k, v in form.items() if isinstance(v, str)}
    try:
        return dict(parse_qsl(body.decode("utf-8"), keep_blank_values=True, max_num_fields=64))
    except (UnicodeDecodeError, ValueError):
        raise ParameterError("form", "the form is not UTF-8 URL-encoded fields") from None
