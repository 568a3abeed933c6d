"""G68 X Y R (Fanuc's coordinate rotation in G17, G69 back): the program's XY turned about its
centre, through lines, incremental moves, an axis left out, arcs by I J and by R, absolute
centres (G90.1), canned-cycle holes, a work offset and cutter compensation: the same points as
the moves turned by hand (LinuxCNC has no G68: the hand is the oracle)."""

import json
import math

import numpy as np
import pytest

from service.errors import ParseError
from service.toolpath.formats import read_toolpath
from service.toolpath.formats.compensation import CompRadii

CENTRE, ANGLE = (10.0, 5.0), 30.0
BODY = """G0 X20 Y5 Z5
G1 Z-1 F100
X40
Y25
G91 X-10 Y5
G90 G3 X20 Y30 I-5 J-5
G2 X20 Y10 R10
G90.1 G3 X30 Y0 I20 J0
G91.1 G1 Y0
G98 G81 X35 Y15 R2 Z-3
X45
G80
G0 Z5
"""


def turned(x: float, y: float, centre=CENTRE, angle=ANGLE) -> tuple[float, float]:
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    dx, dy = x - centre[0], y - centre[1]
    return centre[0] + c * dx - s * dy, centre[1] + s * dx + c * dy


def by_hand(offset=(0.0, 0.0)) -> str:
    """BODY written in part coordinates: each end turned, arcs' centres turned (I J as offsets)."""
    t = lambda x, y: tuple(v + o for v, o in zip(turned(x, y), offset, strict=True))  # noqa: E731
    p = {k: t(*v) for k, v in {"a": (20, 5), "b": (40, 5), "c": (40, 25), "d": (30, 30), "e": (20, 30),
                                "f": (20, 10), "g": (30, 0), "h": (35, 15), "i": (45, 15)}.items()}  # fmt: skip
    cd = t(25, 25)  # the first arc's centre, from d = (30, 30) by I-5 J-5
    cg = t(20, 0)  # the absolute centre of the arc to g
    f = lambda q: f"X{q[0]!r} Y{q[1]!r}"  # noqa: E731
    return (
        f"G0 {f(p['a'])} Z5\nG1 Z-1 F100\n{f(p['b'])}\n{f(p['c'])}\n{f(p['d'])}\n"
        f"G3 {f(p['e'])} I{cd[0] - p['d'][0]!r} J{cd[1] - p['d'][1]!r}\n"
        f"G2 {f(p['f'])} R10\n"
        f"G3 {f(p['g'])} I{cg[0] - p['f'][0]!r} J{cg[1] - p['f'][1]!r}\nG1 {f(p['g'])}\n"
        f"G98 G81 {f(p['h'])} R2 Z-3\n{f(p['i'])}\nG80\nG0 Z5\n"
    )


def read(text: str, **kw):
    return read_toolpath(("G21 G90 G17\n" + text + "M30\n").encode(), format="gcode", **kw)


def test_a_rotated_program_reads_as_its_moves_turned_by_hand():
    ours = read(f"G68 X{CENTRE[0]} Y{CENTRE[1]} R{ANGLE}\n" + BODY + "G69\n")
    hand = read(by_hand())
    assert ours.points.shape == hand.points.shape
    assert np.abs(ours.points - hand.points).max() < 1e-9
    assert "G68 R30 (line 2)" in ours.warnings[0]


def test_rotation_inside_a_work_offset_and_with_compensation():
    offs = json.dumps({"G55": [100.0, 50.0, 0.0]})
    ours = read(f"G55\nG68 X{CENTRE[0]} Y{CENTRE[1]} R{ANGLE}\n" + BODY + "G69\n", work_offsets=offs)
    hand = read(by_hand((100.0, 50.0)))
    assert np.abs(ours.points - hand.points).max() < 1e-9
    contour = "G0 X0 Y-20 Z0\nG1 X0 Y-10 F100\nG41 X0 Y0\nY40\nX40\nG40 X50 Y50\n"
    turned_contour = "".join(
        f"{w} X{turned(x, y, (0, 0))[0]!r} Y{turned(x, y, (0, 0))[1]!r}{z}\n"
        for w, x, y, z in [
            ("G0", 0, -20, " Z0"),
            ("G1", 0, -10, " F100"),
            ("G41", 0, 0, ""),
            ("", 0, 40, ""),
            ("", 40, 40, ""),
            ("G40", 50, 50, ""),
        ]  # fmt: skip
    )
    a = read(f"G68 X0 Y0 R{ANGLE}\n" + contour + "G69\n", radii=CompRadii(one=10.0))
    b = read(turned_contour, radii=CompRadii(one=10.0))
    assert np.abs(a.points - b.points).max() < 1e-9


def test_an_axis_left_out_keeps_its_program_coordinate():
    """Under G68, `X40` alone moves along the program's X: the part's Y changes too."""
    tp = read("G68 X0 Y0 R90\nG0 X0 Y0 Z0\nG1 X40 F100\nY10\n")
    assert np.allclose(tp.points, [[0, 0, 0], [0, 40, 0], [-10, 40, 0]], atol=1e-12)


@pytest.mark.parametrize(
    "program, code",
    [
        ("G68 X0 Y0\n", "transform"),  # no angle
        ("G18\nG68 X0 Z0 R10\n", "transform"),
        ("G91 G68 X0 Y0 R10\n", "transform"),
    ],
)
def test_a_rotation_the_reader_cannot_take_is_refused(program, code):
    with pytest.raises(ParseError) as e:
        read(program)
    assert e.value.issues[0].code == code
