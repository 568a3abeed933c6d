"""Heidenhain conversational at the level of text: a program's blocks (block numbers and
comments stripped, `~` continuations joined) for the reader (heidenhain.py), and the writer."""

from __future__ import annotations

import re

from service.toolpath.model import Toolpath

NUMBER_PREFIX = re.compile(r"\s*\d*\s*")  # the block number


def klartext_blocks(lines: list[str]) -> list[tuple[int, str, int]]:
    """(line, text, column) per block: block numbers and comments stripped, `~` continuations
    joined."""
    out: list[tuple[int, str, int]] = []
    prefix = NUMBER_PREFIX.match
    pending: list | None = None
    for ln, raw in enumerate(lines, start=1):
        pm = prefix(raw)
        start = pm.end() if pm else 0
        cut = raw.find(";", start)
        content = (raw[start:] if cut < 0 else raw[start:cut]).rstrip()
        more = raw.rstrip().endswith("~")
        if pending is not None:
            pending[1] += " " + content.rstrip("~").strip()
            if not more:
                out.append((pending[0], pending[1], pending[2]))
                pending = None
            continue
        if not content or content[0] == "*":
            continue  # an empty or a comment block
        if more:
            pending = [ln, content.rstrip("~").strip(), start + 1]
        else:
            out.append((ln, content, start + 1))
    if pending is not None:
        out.append((pending[0], pending[1], pending[2]))
    return out


def write_heidenhain(path: Toolpath, digits: int = 4, name: str = "MILLCERT") -> str:
    """A Heidenhain conversational program (MM) of a toolpath: L blocks, FMAX for rapids and
    pass breaks."""
    fmt = f"{{:+.{digits}f}}"
    out = [f"0 BEGIN PGM {name} MM"]
    last_feed = None
    for i, (p, rapid, brk) in enumerate(zip(path.points, path.rapid, path.breaks, strict=True)):
        words = f"L X{fmt.format(p[0])} Y{fmt.format(p[1])} Z{fmt.format(p[2])} R0"
        f = path.feed[i]
        if rapid or brk:
            words += " FMAX"
            last_feed = None
        elif f == f and f != last_feed:
            words += f" F{f:g}"
            last_feed = f
        out.append(f"{i + 1} {words}")
    out.append(f"{len(path) + 1} END PGM {name} MM")
    return "\n".join(out) + "\n"
