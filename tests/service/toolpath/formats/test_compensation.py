"""Cutter radius compensation (G41/G42/G40) against LinuxCNC's own interpreter, rs274: the
compensated path we read is rs274's, both ways (every canonical move's end is one of our points,
in order, and every one of our points lies on rs274's lines and arcs), to its printed precision;
the control's errors are refused at the block rs274 refuses; and a compensated contour reads as
exactly the tool-centre path written out by hand. The radius comes from where a control takes
it: D n is tool n (the request's table, the post's tool comment, the request's one tool)."""

import math

import numpy as np
import pytest

from service.errors import ParseError
from service.toolpath.formats import read_toolpath
from service.toolpath.formats.compensation import CompRadii
from tests.helpers.rs274 import canonical, needs_rs274

DIAMETER = 10.0  # mm: T1 of the tool table, and the request's one tool
# rs274's standalone tool table is in inches: T1 of 10 mm
TOOL_TABLE = f"T1 P1 Z0 D{DIAMETER / 25.4!r}\n"
HEAD = "G21 G90 G17 G40 G49 G80\nT1 M6\nG0 X-20 Y-20 Z5\nG1 Z0 F500\n"
TAIL = "M2\n"


def _turned(turns: list[float]) -> str:
    """Straight moves of 50 mm turning by each angle (radians) in turn: corners about the
    tangent tolerance (0.05 rad) on both sides, convex and concave."""
    x, y, a, out = 50.0, 0.0, 0.0, ["X50"]
    for d in turns:
        a += d
        x, y = x + 50 * math.cos(a), y + 50 * math.sin(a)
        out.append(f"X{x:.6f} Y{y:.6f}")
    return "\n".join(out) + f"\nG40 X{x + 50:.6f} Y{y - 50:.6f}\n"


PROGRAMS = {
    "lines, convex and concave, an arc inside": (
        "G41 X0 Y0\nX50\nY50\nG3 X0 Y50 I-25 J0\nG1 X20 Y30\nY0\nX0\nG40 X-20 Y-20\n"
    ),
    "corners about the tangent tolerance": "G41 X0 Y0\n"
    + _turned([-0.04, 0.06, -0.06, 0.0505, -0.0505, 0.0495, -0.0495]),
    "a Z move held with the move before it": "G41 X0 Y0\nX50\nZ-1\nX60 Y2\nX70 Y10\nG40 X80 Y-20\n",
    "an arc entry": "G41 G3 X0 Y0 I10 J10\nG1 X50\nG40 X60 Y-20\n",
    "G42 around arcs of both senses": (
        "G42 X0 Y0\nY40\nG2 X20 Y60 R20\nG1 X40\nG3 X60 Y80 I0 J20\nG1 X80\nG2 X80 Y20 I0 J-30\nG1 X40 Y0\n"
        "G3 X20 Y-5 R30\nG1 X0 Y0\nG40 X-20 Y-20\n"
    ),
    "arc to arc, concave and convex, a reversal onto an arc": (
        "G41 X0 Y0\nX30\nG3 X50 Y20 I0 J20\nG2 X70 Y40 I20 J0\nG1 X70 Y60\nG2 X50 Y60 I-10 J0\n"
        "G3 X30 Y60 I-10 J0\nG1 X0 Y60\nY0\nG40 X-20 Y-20\n"
    ),
    "helical full circles after a concave entry": (
        "G41 X0 Y-30\nG3 X0 Y-30 I0 J30 Z-2\nG3 X0 Y-30 I0 J30\nG1 X10\nG40 X20 Y-40\n"
    ),
    "a line going back on itself": "G41 X0 Y0\nX50\nX20\nY30\nG40 X-20 Y30\n",
    "a line going back onto an arc": "G41 X0 Y0\nX50\nG3 X30 Y0 I-10 J0\nG1 Y30\nG40 X-20 Y30\n",
    "an arc going back onto a line": "G41 X0 Y0\nG2 X40 Y0 I20 J0\nG1 X10 Y0\nY-30\nG40 X-20 Y-30\n",
    "rapids and feeds under compensation": "G41 G0 X0 Y0\nG1 X40 F300\nG0 Y40\nG1 X0 F800\nG40 G0 X-20 Y-20\n",
}


def numbered(body: str, head: str = HEAD) -> str:
    return "".join(f"N{i} {line}\n" for i, line in enumerate((head + body + TAIL).splitlines(), start=1))


def rs274(program: str, tmp_path) -> tuple[list[tuple], str]:
    """rs274's canonical moves, each (kind, end xyz, centre xy or None, rotation), and its
    message when it stopped at a block (else "")."""
    moves, stopped = canonical(program, tmp_path, TOOL_TABLE)
    return [(m.kind, m.end, m.centre, m.rotation) for m in moves], stopped


TOL = 5.01e-5 * math.sqrt(2) + 1e-9  # rs274 prints 4 decimals of a mm
ARC_TOL = 2 * TOL  # a point on an arc: its centre and its start are both rounded


def _distance_to(move, start: np.ndarray, p: np.ndarray) -> float:
    """XY distance from p to one canonical move that starts at `start`."""
    kind, end, centre, rot = move
    if kind == "line":
        d = end[:2] - start[:2]
        n = float(d @ d)
        k = 0.0 if n == 0 else min(1.0, max(0.0, float((p[:2] - start[:2]) @ d) / n))
        return float(np.hypot(*(start[:2] + k * d - p[:2])))
    c = np.array(centre)
    a0, a1, ap = (math.atan2(q[1] - c[1], q[0] - c[0]) for q in (start, end, p))
    sweep = ((a1 - a0) if rot > 0 else (a0 - a1)) % (2 * math.pi) or 2 * math.pi
    at = ((ap - a0) if rot > 0 else (a0 - ap)) % (2 * math.pi)
    if at <= sweep + 1e-9:
        r = math.hypot(*(start[:2] - c))
        return abs(math.hypot(*(p[:2] - c)) - r)
    return min(float(np.hypot(*(p[:2] - start[:2]))), float(np.hypot(*(p[:2] - end[:2]))))


def agree(program: str, tmp_path) -> int:
    """Both ways: rs274's ends among our points in order, our points on rs274's moves; the
    number of rs274's moves."""
    theirs, stopped = rs274(program, tmp_path)
    assert not stopped, stopped
    ours = read_toolpath(program.encode(), format="gcode", dialect="linuxcnc", radii=CompRadii(one=DIAMETER)).points
    k = 0
    for _, end, _, _ in theirs:  # every end is one of our points, in their order
        d = np.abs(ours[k:] - end).max(axis=1)
        j = int(np.argmax(d <= TOL)) if (d <= TOL).any() else -1
        assert j >= 0, (end, "not among our points after", ours[k - 1] if k else None)
        k += j
    assert k == len(ours) - 1
    starts = [theirs[0][1]] + [m[1] for m in theirs[:-1]]
    for p in ours[1:]:  # and every point of ours on one of their moves
        slack = [_distance_to(m, s, p) - (ARC_TOL if m[0] == "arc" else TOL)
                 for m, s in zip(theirs[1:], starts[1:], strict=True)]  # fmt: skip
        assert min(slack) <= 0, p
    return len(theirs)


@needs_rs274
@pytest.mark.parametrize("body", list(PROGRAMS.values()), ids=list(PROGRAMS))
def test_the_compensated_path_is_rs274s(body, tmp_path):
    assert agree(numbered(body), tmp_path) >= 4


@needs_rs274
def test_an_inch_program_with_d_from_the_tool_table_is_rs274s(tmp_path):
    """G20, D1 naming tool 1 of the request's tool table (a 10 mm tool, 0.3937 in)."""
    body = "G41 D1 X0 Y0\nX2\nG3 X2 Y1 I0 J0.5\nG1 X0\nY0\nG40 X-1 Y-1\n"
    program = numbered(body, head="G20 G90 G17 G40 G49 G80\nT1 M6\nG0 X-1 Y-1 Z0.2\nG1 Z0 F20\n")
    theirs, stopped = rs274(program, tmp_path)
    assert not stopped, stopped
    ours = read_toolpath(program.encode(), format="gcode", dialect="linuxcnc", radii=CompRadii(((1, DIAMETER),)))
    ends = [m[1] * 25.4 for m in theirs]
    for end in ends:
        assert np.abs(ours.points - end).max(axis=1).min() <= 5.01e-5 * 25.4 * math.sqrt(2)


# the control's errors: (program body, our code, the block rs274 stops at, its line in the body)
ERRORS = [
    ("G41 X-18 Y-18\nX50\nG40 X-20 Y-20\n", "compensation-entry", 1),  # 2.8 mm entry, R 5
    ("G41 X0 Y0\nX50\nG3 X50 Y8 I0 J4\nG1 X0\nG40 X-20 Y-20\n", "compensation-arc", 3),  # R 4 inside, tool R 5
    ("G41 X0 Y0\nX50\nY3\nX0\nG40 X-20 Y-20\n", "compensation-gouge", 4),  # a 3 mm step the tool cannot reach
    ("G41 X0 Y0\nX50\nG40 G2 X60 Y-10 I5 J-5\n", "compensation-exit", 3),
    ("G41 X0 Y0\nX50\nG41 Y3\nG40 X-20 Y-20\n", "compensation-on", 3),
    ("G41 X0 Y0\nX50\nG81 X5 R2 Z-3\nG80\nG40 X-20 Y-20\n", "compensation-on", 3),
]


@needs_rs274
@pytest.mark.parametrize("body, code, line", ERRORS, ids=[e[1] + f"-{i}" for i, e in enumerate(ERRORS)])
def test_the_controls_errors_are_refused_where_rs274_stops(body, code, line, tmp_path):
    program = numbered(body)
    n = len(HEAD.splitlines()) + line
    _, stopped = rs274(program, tmp_path)
    assert stopped, "rs274 ran it"
    with pytest.raises(ParseError) as e:
        read_toolpath(program.encode(), format="gcode", dialect="linuxcnc", radii=CompRadii(one=DIAMETER))
    assert (e.value.issues[0].code, e.value.issues[0].line) == (code, n), e.value.issues


@pytest.mark.parametrize(
    "body, code",
    [
        ("T2 M6\nG41 D2 X0 Y0\nX50\nG40 X-20 Y-20\n", "compensation-radius"),  # two tools: the request's is neither
        ("G41 D1.5 X0 Y0\n", "compensation-radius"),
        ("G18\nG41 X0 Z0\n", "compensation-plane"),
        ("G41 X0 Y0\nG18\nX50\n", "compensation-on"),
        ("G41 X0 Y0\nX50\nG28 Z10\n", "compensation-on"),
        ("G41 X0 Y0\nX50\nT2 M6\n", "compensation-on"),
        ("G41.1 X0 Y0\n", "compensation-radius"),  # LinuxCNC's dynamic form needs its diameter D
        ("G40 D1 X0\n", "unsupported-word"),  # D goes with G41/G42
    ],
)
def test_what_a_control_could_not_run_is_refused_with_its_line(body, code):
    program = numbered(body)
    with pytest.raises(ParseError) as e:
        read_toolpath(program.encode(), format="gcode", radii=CompRadii(one=DIAMETER))
    assert e.value.issues[0].code == code, e.value.issues


def _read(program: str, **radii) -> np.ndarray:
    return read_toolpath(program.encode(), format="gcode", radii=CompRadii(**radii)).points


def left_side(points: np.ndarray) -> float:
    """Where the tool runs along the contour's left side (x = 0, y from 0 to 40)."""
    side = points[(points[:, 1] >= 0) & (points[:, 1] <= 40)]
    return float(side[:, 0].min())


# an outside contour, climb-milled (G41 clockwise): a 40 mm square with a rounded corner
CONTOUR = "G1 X0 Y-20\nG41 D1 X0 Y0\nY40\nX30\nG2 X40 Y30 R10\nG1 Y0\nX0\nG40 X-20 Y-20\n"
# the same by hand: the tool's centre 5 mm outside, a 5 mm arc round each convex corner, the
# rounded corner's arc 5 mm larger
BY_HAND = (
    "G1 X0 Y-20\nX-5 Y0\nY40\nG2 X0 Y45 I5 J0\nG1 X30\nG2 X45 Y30 I0 J-15\nG1 Y0\nG2 X40 Y-5 I-5 J0\nG1 X0\nX-20 Y-20\n"
)


def test_a_g41_contour_reads_as_its_tool_centre_path_by_hand():
    ours = _read(numbered(CONTOUR), one=DIAMETER)
    hand = _read(numbered(BY_HAND))
    assert ours.shape == hand.shape
    assert np.abs(ours - hand).max() < 1e-9


def test_the_radius_comes_from_the_posts_tool_comment_and_the_wear():
    fusion = "(T1 D=10. CR=0. - FLAT END MILL)\n"
    with_comment = _read(fusion + numbered(CONTOUR))
    assert np.abs(with_comment - _read(numbered(CONTOUR), one=DIAMETER)).max() < 1e-12
    # comp_wear adds to the radius: the square's side moves out by it
    worn = _read(fusion + numbered(CONTOUR), wear=0.1)
    assert left_side(worn) == pytest.approx(-5.1, abs=1e-9)
    # wear mode: the post already offset the path; G41 moves it by the wear only
    as_wear = _read(numbered(CONTOUR), one=DIAMETER, mode="wear")
    assert left_side(as_wear) == pytest.approx(0.0, abs=1e-9)


def test_mastercam_wear_comp_in_the_tool_comment_is_taken_as_the_wear_only():
    control = "( T1 | FLAT END MILL - 10 | H1 | D1 | CONTROL COMP | TOOL DIA. - 10. )\n"
    wear = control.replace("CONTROL COMP", "WEAR COMP")
    by_control = _read(control + numbered(CONTOUR))
    assert left_side(by_control) == pytest.approx(-5.0, abs=1e-9)
    by_wear = read_toolpath((wear + numbered(CONTOUR)).encode(), format="gcode")
    assert left_side(by_wear.points) == pytest.approx(0.0, abs=1e-9)
    assert any("WEAR COMP" in w for w in by_wear.warnings)
    # unless the request says otherwise
    assert left_side(_read(wear + numbered(CONTOUR), mode="control", one=DIAMETER)) == pytest.approx(-5.0, abs=1e-9)


def test_d_names_a_tool_of_the_table_and_g41_1_takes_a_diameter():
    two = "T1 M6\nT2 M6\n"  # two tools: D says which one's radius
    body = numbered(two + CONTOUR.replace("D1", "D2"))
    assert left_side(_read(body, tools=((1, 4.0), (2, 10.0)))) == pytest.approx(-5.0, abs=1e-9)
    dynamic = numbered(CONTOUR.replace("G41 D1", "G41.1 D8"))
    assert left_side(_read(dynamic)) == pytest.approx(-4.0, abs=1e-9)
    d0 = numbered(CONTOUR.replace("D1", "D0"))
    assert left_side(_read(d0, one=DIAMETER)) == pytest.approx(0.0, abs=1e-9)


def test_the_report_says_what_radius_it_took_and_where_a_fanuc_entry_may_differ():
    tp = read_toolpath(numbered("G41 X0 Y0\nX50\nY50\nG40 X-20 Y-20\n").encode(), format="gcode", dialect="fanuc",
                       radii=CompRadii(one=DIAMETER))  # fmt: skip
    said = " ".join(tp.warnings)
    assert "compensated to the left (G41) by 5 mm" in said and "request's tool" in said
    assert "start-up type" in said  # the entry at 45 deg to the move after it
    straight = read_toolpath(numbered("G41 X0 Y-20\nX50\nY50\nG40 X-20 Y-20\n").encode(), format="gcode",
                             dialect="fanuc", radii=CompRadii(one=DIAMETER))  # fmt: skip
    assert "start-up type" not in " ".join(straight.warnings)  # an entry in line: every control agrees
