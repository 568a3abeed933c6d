"""LinuxCNC's standalone interpreter, rs274 (Debian's linuxcnc-uspace; `.ci/run` installs it), as
the reader's oracle: its canonical moves for a program, in the part's frame."""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass

import numpy as np
import pytest

from tests.helpers.processes import run

RS274 = shutil.which("rs274")
needs_rs274 = pytest.mark.skipif(RS274 is None, reason="no rs274 (apt-get install linuxcnc-uspace)")
_CANON = re.compile(r"\b(SET_G5X_OFFSET|SET_G92_OFFSET|STRAIGHT_TRAVERSE|STRAIGHT_FEED|ARC_FEED)\((.*)\)")


@dataclass(frozen=True)
class Move:
    kind: str  # "line" or "arc"
    end: np.ndarray  # mm, in the part's frame
    centre: tuple[float, float] | None = None  # an XY arc's, in the part's frame
    rotation: int = 0  # an arc's: > 0 counter-clockwise


def canonical(program: str, tmp_path, tool_table: str | None = None) -> tuple[list[Move], str]:
    """rs274's moves for an mm program in G17 (each printed position taken through the G5x and
    G92 offsets rs274 announces before it), and the message it stopped with ("" when it ran to
    its end)."""
    (tmp_path / "p.ngc").write_text(program)
    args = [RS274, "-g", str(tmp_path / "p.ngc")]
    if tool_table is not None:
        (tmp_path / "tool.tbl").write_text(tool_table)
        args[1:1] = ["-t", str(tmp_path / "tool.tbl")]
    out = run(args, timeout=60)
    g5x, g92, moves = np.zeros(3), np.zeros(3), []
    for line in out.stdout.splitlines():
        m = _CANON.search(line)
        if not m:
            continue
        v = [float(x) for x in m.group(2).split(",")]
        if m.group(1) == "SET_G5X_OFFSET":
            g5x = np.array(v[1:4])
        elif m.group(1) == "SET_G92_OFFSET":
            g92 = np.array(v[:3])
        elif m.group(1) == "ARC_FEED":
            shift = g5x + g92
            centre = (v[2] + shift[0], v[3] + shift[1])
            moves.append(Move("arc", np.array([v[0], v[1], v[5]]) + shift, centre, int(v[4])))
        else:
            moves.append(Move("line", np.array(v[:3]) + g5x + g92))
    text = out.stdout + out.stderr
    stopped = next((ln for ln in text.splitlines() if ln and ln[0].isupper() and not ln.startswith("N")), "")
    return moves, stopped


def canonical_ends(program: str, tmp_path, tool_table: str | None = None) -> np.ndarray:
    """The ends of rs274's moves (part frame, mm) of a program it runs to its end."""
    moves, stopped = canonical(program, tmp_path, tool_table)
    assert not stopped, stopped
    return np.array([m.end for m in moves])
