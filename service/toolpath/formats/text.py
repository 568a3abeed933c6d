"""Bytes to lines, with the checks every text format shares: size, NUL bytes, UTF-8, line
length — each an issue with line and column."""

from __future__ import annotations

from service.errors import LimitError, ParseError, ParseIssue
from service.toolpath.model import Limits


def _line_col(data: bytes, offset: int) -> tuple[int, int]:
    line = data.count(b"\n", 0, offset) + 1
    start = data.rfind(b"\n", 0, offset) + 1
    return line, offset - start + 1


ACCEPTED = "G-code, Heidenhain conversational, APT CLDATA, or JSON or CSV CL points"
_MAGIC = (
    (b"\x89PNG\r\n\x1a\n", "a PNG image"),
    (b"\xff\xd8\xff", "a JPEG image"),
    (b"GIF8", "a GIF image"),
    (b"%PDF-", "a PDF document"),
    (b"PK\x03\x04", "a zip archive (programs in a zip go to POST /v1/batches), or a 3MF mesh, an Office document"),
    (b"\x1f\x8b", "a gzip archive"),
    (b"7z\xbc\xaf\x27\x1c", "a 7-Zip archive"),
    (b"Rar!", "a RAR archive"),
    (b"\xd0\xcf\x11\xe0", "an old Office document"),
    (b"ISO-10303-21", "a STEP model (a part goes to POST /v1/parts, or millcert check --part)"),
)


def file_kind(data: bytes) -> str | None:
    """What an upload is when it is a kind of file no toolpath is: an image, a document, an
    archive, a mesh (STL, OBJ), a CAD model (STEP, IGES, DXF); None otherwise."""
    head = data[:4096]
    for magic, kind in _MAGIC:
        if head.startswith(magic) or (magic == b"ISO-10303-21" and head.lstrip().startswith(magic)):
            return kind
    if len(data) >= 84 and len(data) == 84 + 50 * int.from_bytes(data[80:84], "little") and b"\x00" in head:
        return "a binary STL mesh (a triangulated surface, not a toolpath)"
    text = head.decode("latin-1").lstrip()
    low = text.lower()
    if low.startswith("solid") and "facet normal" in low:
        return "an ASCII STL mesh (a triangulated surface, not a toolpath)"
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    if sum(ln.startswith("v ") for ln in lines) >= 3 and any(ln.startswith("f ") for ln in lines):
        return "an OBJ mesh (a triangulated surface, not a toolpath)"
    if low.startswith("0\nsection") or low.startswith("0\r\nsection"):
        return "a DXF drawing"
    first = text.split("\n", 1)[0].rstrip("\r")
    if len(first) == 80 and first[72] == "S" and first[73:].strip().isdigit():
        return "an IGES model"
    return None


def decode(data: bytes | str, limits: Limits, fmt: str) -> str:
    """UTF-8 text of an upload, or a ParseError saying where it is not text (or what it is,
    when it is an image, an archive, a mesh, a model)."""
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogatepass")
    kind = file_kind(data)
    if kind is not None:
        raise ParseError(
            [ParseIssue(1, 1, "not-a-toolpath", f"the file is {kind}, not a toolpath: send {ACCEPTED}")], fmt
        )
    if len(data) > limits.max_bytes:
        raise LimitError("max_bytes", f"the file has {len(data)} bytes, more than the limit of {limits.max_bytes}")
    nul = data.find(b"\x00")
    if nul >= 0:
        line, col = _line_col(data, nul)
        raise ParseError([ParseIssue(line, col, "nul-byte", "NUL byte in the file: it is not text")], fmt)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line, col = _line_col(data, exc.start)
        raise ParseError(
            [ParseIssue(line, col, "encoding", f"not UTF-8 (byte 0x{data[exc.start]:02x})")], fmt
        ) from None
    if text.startswith("\ufeff"):
        text = text[1:]
    return text


def split_lines(text: str, limits: Limits, fmt: str) -> list[str]:
    """Lines without their ends (LF or CRLF); a line over the length limit is an issue."""
    if "\r" in text:
        text = text.replace("\r\n", "\n")
        cr = text.find("\r")
        if cr >= 0:
            line = text.count("\n", 0, cr) + 1
            col = cr - (text.rfind("\n", 0, cr) + 1) + 1
            raise ParseError([ParseIssue(line, col, "bare-cr", "carriage return without line feed")], fmt)
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    maxlen = limits.max_line_length
    if lines and max(map(len, lines)) > maxlen:
        issues = [
            ParseIssue(i + 1, maxlen + 1, "line-too-long", f"line of {len(ln)} characters, over {maxlen}")
            for i, ln in enumerate(lines)
            if len(ln) > maxlen
        ][: limits.max_errors]
        raise ParseError(issues, fmt)
    return lines
