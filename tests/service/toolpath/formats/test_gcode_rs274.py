"""The G-code reader against an independent interpreter: LinuxCNC's standalone rs274 (Debian's
linuxcnc-uspace; `.ci/run` installs it). Programs written here, each block numbered by its line
(N1, N2, …) so that rs274's canonical moves and our points meet line by line: every straight
move's end point equal within rs274's printed precision (4 decimals of the program's unit), every
arc's chord points on rs274's arc and its end on the arc's end. Moves to machine positions (G28,
G53) and moves before the path's first known position are the only ones rs274 has and we do not.
"""

import math
import re
import shutil
from collections import defaultdict

import numpy as np
import pytest

from service.toolpath.formats import read_toolpath
from tests.helpers.processes import run

RS274 = shutil.which("rs274")
pytestmark = pytest.mark.skipif(RS274 is None, reason="no rs274 (apt-get install linuxcnc-uspace)")

TOOL_TABLE = "T1 P1 Z0 D10 ;ball, no length: the controlled point is the programmed one\n"
CANON = re.compile(
    r"^\s*\d+\s+N(\d+)\s+(STRAIGHT_TRAVERSE|STRAIGHT_FEED|ARC_FEED|USE_LENGTH_UNITS|SELECT_PLANE)\((.*)\)"
)

MM_PROGRAM = """%
G21 G90 G17 G40 G49 G80 G94
T1 M6
G53 G0 Z0
G0 X0 Y0
G43 Z20 H1
G0 X10 Y10
Z5
G1 Z0 F500
X30 Y10
G2 X40 Y20 I0 J10
G3 X30 Y30 R10
G2 X20 Y30 R-5
G18 G2 X15 Z-5 I0 K-5
G19 G3 Y25 Z0 J-5 K0
G17 G2 X20 Y30 Z-1 I5 J0
G3 X20 Y30 I5 J0
G91 G1 X5 Y-2.5
G90 G90.1 G2 X35 Y27.5 I30 J27.5
G91.1 G1 Z-0.5
G0 Z10
G98 G81 X50 Y50 R2 Z-3 F200
X60
G99 X70
G82 X80 R2 Z-4 P0.5
G83 X90 R2 Z-10 Q3
G73 X100 R2 Z-10 Q3
G85 X110 R2 Z-4
G89 X120 R2 Z-4 P0.2
M3 S1000
G86 X130 R2 Z-4 P0.2
G80
G0 Z20
G91 G98 G81 X5 R-18 Z-5 L3
G90 G80
G98 G84 X150 Y50 R2 Z-5 F100
M4
G74 X160 Y50 R2 Z-5
G80
M5
G28 G91 Z0
G90
G49
M2
%
"""

INCH_PROGRAM = """%
(T1 D=0.25 CR=0.125 - BALL END MILL)
G90 G94 G17 G91.1
G20
G53 G0 Z0.
T1 M6
S5000 M3
G54
M8
G0 X0.5 Y0.5
G43 Z0.6 H1
G0 Z0.2
G1 Z-0.05 F20.
X1.5
G3 X2. Y1. I0. J0.5
G2 X2.5 Y1.5 R0.5
G1 Y2.
G0 Z0.6
G98 G83 X1. Y1. Z-0.5 R0.1 Q0.1 F10.
X1.5
G99 G81 X2. Y1. Z-0.2 R0.1
X2.5
G80
G0 Z0.6
M9
G53 G0 Z0.
M30
%
"""


def numbered(program: str) -> str:
    """Each block numbered by its line; % lines and comments left as they are."""
    out = []
    for i, line in enumerate(program.split("\n"), start=1):
        out.append(line if not line.strip() or line.startswith(("%", "(")) else f"N{i} {line}")
    return "\n".join(out)


def canonical(program: str, tmp_path) -> dict[int, list[tuple[str, list[float]]]]:
    """rs274's moves per line: (kind, numbers in mm; an arc's also its plane)."""
    (tmp_path / "tool.tbl").write_text(TOOL_TABLE)
    (tmp_path / "p.ngc").write_text(program)
    out = run([RS274, "-t", str(tmp_path / "tool.tbl"), "-g", str(tmp_path / "p.ngc")], timeout=60)
    # rs274 stops at a block it refuses, printing its reason and the block itself
    source = {line.strip() for line in program.split("\n") if line.strip()}
    refused = [line for line in (out.stdout + out.stderr).splitlines() if line.strip() in source]
    assert not refused, (refused, out.stdout[-1500:] + out.stderr)
    moves: dict[int, list] = defaultdict(list)
    scale, plane = 1.0, "XY"
    for line in out.stdout.splitlines():
        m = CANON.match(line)
        if not m:
            continue
        n, kind, args = int(m.group(1)), m.group(2), m.group(3)
        if kind == "USE_LENGTH_UNITS":
            scale = 25.4 if "INCHES" in args else 1.0
        elif kind == "SELECT_PLANE":
            plane = args.replace("CANON_PLANE_", "")
        else:
            nums = [float(v) for v in args.split(",")]
            moves[n].append((kind, nums, scale, plane))
    return moves


def _arc_xyz(nums, scale, plane):
    """End point, centre (in the plane's axes) and axis indices of an ARC_FEED."""
    first_end, second_end, first_c, second_c, _rot, axis_end = nums[:6]
    # rs274ngc's canonical arcs: XY (first x, second y), YZ (y, z), XZ (z, x)
    a, b, n = {"XY": (0, 1, 2), "YZ": (1, 2, 0), "XZ": (2, 0, 1)}[plane]
    end = [0.0, 0.0, 0.0]
    end[a], end[b], end[n] = first_end * scale, second_end * scale, axis_end * scale
    return np.array(end), (first_c * scale, second_c * scale), (a, b)


def compare(program: str, tmp_path, dialect: str = "linuxcnc") -> int:
    """Line by line, our points against rs274's moves; the number of moves compared."""
    text = numbered(program)
    theirs = canonical(text, tmp_path)
    path = read_toolpath(text.encode(), format="gcode", dialect=dialect)
    ours: dict[int, list[np.ndarray]] = defaultdict(list)
    for p, ln in zip(path.points, path.line, strict=True):
        ours[int(ln)].append(p)
    first_line = int(path.line[0])
    lines = program.split("\n")
    compared = 0
    for n in sorted(set(theirs) | set(ours)):
        mine, canon = ours.get(n, []), theirs.get(n, [])
        source = lines[n - 1]
        if not mine:
            # what rs274 knows and we do not: machine positions, and the moves before the path starts
            assert n < first_line or re.search(r"G(28|30|53)\b", source), (n, source, canon)
            continue
        assert canon, (n, source, "we move, rs274 does not")
        if re.search(r"G(28|30)\b", source):  # the move home, which we do not know, after the intermediate point
            canon = canon[: len(mine)]
        k = 0
        for kind, nums, scale, plane in canon:
            tol = 5.01e-5 * scale + 1e-9
            if kind == "ARC_FEED":
                end, centre, (a, b) = _arc_xyz(nums, scale, plane)
                r = None
                while k < len(mine):
                    p = mine[k]
                    rho = math.hypot(p[a] - centre[0], p[b] - centre[1])
                    r = rho if r is None else r
                    assert abs(rho - r) < 2 * tol + 1e-6 * r, (n, source, "a chord point off rs274's arc")
                    k += 1
                    if np.abs(p - end).max() <= tol:
                        break
                else:
                    raise AssertionError((n, source, "the arc's end not reached"))
            else:
                end = np.array(nums[:3]) * scale
                assert k < len(mine), (n, source, "fewer moves than rs274", canon)
                assert np.abs(mine[k] - end).max() <= tol, (n, source, mine[k], end)
                k += 1
            compared += 1
        assert k == len(mine), (n, source, "more points than rs274's moves")
    return compared


def test_mm_program_agrees_with_rs274(tmp_path):
    assert compare(MM_PROGRAM, tmp_path) > 80


def test_inch_program_agrees_with_rs274(tmp_path):
    assert compare(INCH_PROGRAM, tmp_path) > 25


def test_the_fanuc_reading_of_a_common_program_is_the_same(tmp_path):
    """A program in the constructs Fanuc and LinuxCNC share reads the same in both dialects."""
    common = INCH_PROGRAM
    a = read_toolpath(numbered(common).encode(), format="gcode", dialect="fanuc")
    b = read_toolpath(numbered(common).encode(), format="gcode", dialect="linuxcnc")
    assert np.array_equal(a.points, b.points) and np.array_equal(a.line, b.line)
