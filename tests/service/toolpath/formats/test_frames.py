"""Work offsets (G54-G59.3, G54.1 P n, from the request or G10 L2/L20) and shifts (G92, G52,
G92.1/.2/.3) against rs274: its canonical moves are in the coordinates of the active system,
so each is taken through the offsets rs274 announces (SET_G5X_OFFSET, SET_G92_OFFSET) to the
part's frame, where ours are; and a program through offsets reads exactly as its moves written
out by hand in the part's coordinates."""

import json

import numpy as np
import pytest

from service.errors import ParameterError, ParseError
from service.toolpath.formats import read_toolpath
from tests.helpers.rs274 import canonical_ends, needs_rs274

OFFSETS = {"G55": [100.0, 50.0, -10.0], "G59.1": [-30.0, 20.0, 0.0]}
# the request's offsets as the file would set them on a LinuxCNC control (P2 is G55, P7 G59.1)
SET_IN_FILE = "G10 L2 P2 X100 Y50 Z-10\nG10 L2 P7 X-30 Y20 Z0\n"
PROGRAM = """G21 G90 G17 G40 G49 G80
G0 X0 Y0 Z5
G55
G0 X0 Y0
G1 Z-1 F100
X10
G2 X20 Y0 I5 J0
G90.1 G3 X10 Y0 I15 J0
G91.1
G81 X30 Y10 R2 Z-3
G80
G92 X0 Y0
G1 X5
G92.2
X5
G92.3
X6
G92.1
X5
G52 X20 Y5
G1 X1 Y1
G59.1 X1
G3 X1 Y41 I0 J5
G10 L20 P0 X0 Y0
G1 X2
G54 G1 X1 Y1 Z3
M2
"""
# the same with the offsets set where a LinuxCNC program would set them, after its units
FILE_PROGRAM = PROGRAM.replace("G80\n", "G80\n" + SET_IN_FILE, 1)


@needs_rs274
def test_offsets_and_shifts_place_the_path_where_rs274_does(tmp_path):
    theirs = canonical_ends(FILE_PROGRAM, tmp_path)
    path = read_toolpath(PROGRAM.encode(), format="gcode", dialect="linuxcnc", work_offsets=json.dumps(OFFSETS))
    ours = path.points
    k = 0
    for end in theirs:  # every move's end among our points, in order (ours has the arcs' chords too)
        d = np.abs(ours[k:] - end).max(axis=1)
        assert (d <= 5.01e-5).any(), (end, ours[k])
        k += int(np.argmax(d <= 5.01e-5))
    assert k == len(ours) - 1
    said = path.warnings[0]
    assert said.startswith("coordinates through work offsets") and "G55 (line 3)" in said and "G92 (line 12)" in said


@needs_rs274
def test_offsets_set_in_the_file_need_none_in_the_request(tmp_path):
    theirs = canonical_ends(FILE_PROGRAM, tmp_path)
    ours = read_toolpath(FILE_PROGRAM.encode(), format="gcode", dialect="linuxcnc").points
    assert np.abs(ours[-1] - theirs[-1]).max() <= 5.01e-5 and len(ours) > len(theirs)


BY_HAND = """G21 G90 G17
G0 X0 Y0 Z5
X100 Y50
G1 Z-11 F100
X110
G2 X120 Y50 I5 J0
G3 X110 Y50 I-5 J0
"""


def test_a_program_through_g55_reads_as_its_moves_written_by_hand():
    through = "G21 G90 G17\nG0 X0 Y0 Z5\nG55\nG0 X0 Y0\nG1 Z-1 F100\nX10\nG2 X20 Y0 I5 J0\nG90.1 G3 X10 Y0 I15 J0\n"
    a = read_toolpath(through.encode(), format="gcode", work_offsets=json.dumps(OFFSETS))
    b = read_toolpath(BY_HAND.encode(), format="gcode")
    assert a.points.shape == b.points.shape and np.abs(a.points - b.points).max() < 1e-9


def test_g52_shifts_like_the_moves_written_there():
    a = read_toolpath(b"G21 G90\nG0 X0 Y0 Z5\nG52 X10 Y-5\nG1 X1 Y1 F100\nG2 X3 Y1 R1\n", format="gcode")
    b = read_toolpath(b"G21 G90\nG0 X0 Y0 Z5\nG1 X11 Y-4 F100\nG2 X13 Y-4 R1\n", format="gcode")
    assert np.abs(a.points - b.points).max() < 1e-12


@pytest.mark.parametrize(
    "program, code, line",
    [
        ("G21\nG0 X0 Y0 Z5\nG56 X1\n", "work-offset", 3),  # G56 given neither in the request nor the file
        ("G21\nG92 X0\n", "position-unknown", 2),
        ("G21\nG0 X0 Y0 Z5\nG10 L20 P2 X0 R1\n", "transform", 3),
        ("G21\nG0 X0 Y0 Z5\nG10 L2 P10 X0\n", "work-offset", 3),
        ("G21\nG0 X0 Y0 Z5\nG54.1 X1\n", "work-offset", 3),  # no P
    ],
)
def test_what_the_file_does_not_define_is_refused_at_its_line(program, code, line):
    with pytest.raises(ParseError) as e:
        read_toolpath(program.encode(), format="gcode", work_offsets=json.dumps(OFFSETS))
    assert (e.value.issues[0].code, e.value.issues[0].line) == (code, line), e.value.issues
    if code == "work-offset" and "G56" in program:
        assert 'work_offsets={"G56": [x, y, z]}' in e.value.issues[0].message


@pytest.mark.parametrize(
    "text", ["{", "[]", "{}", '{"G53": [0, 0, 0]}', '{"G55": [0, 0]}', '{"G55": [0, 0, true]}', '{"G55": [1e9, 0, 0]}',
             '{"G54.1 P0": [0, 0, 0]}', '{"G55": [NaN, 0, 0]}'],
)  # fmt: skip
def test_bad_work_offsets_are_a_parameter_error(text):
    with pytest.raises(ParameterError) as e:
        read_toolpath(b"G21\nG0 X0 Y0 Z0\n", format="gcode", work_offsets=text)
    assert e.value.param == "work_offsets"


def test_g54_1_p_and_a_moved_g54():
    offs = json.dumps({"G54": [1, 2, 3], "G54.1 P7": [10, 0, 0]})
    tp = read_toolpath(b"G21 G90\nG0 X0 Y0 Z0\nG54.1 P7 G0 X1\nG54 X1\n", format="gcode", work_offsets=offs)
    assert tp.points.tolist() == [[1, 2, 3], [11, 2, 3], [2, 2, 3]]
