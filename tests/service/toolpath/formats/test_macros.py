"""Variables, expressions, loops and subprograms: what the control runs before it moves.
LinuxCNC's o-words and parameters against rs274's own run of the same program; Fanuc's macro B,
M98/M99, G65 and Haas M97 against the same moves written out by hand; and every way a program
cannot run (a recursion, an endless loop, a division by zero, a variable never set, a
subprogram the file does not hold) refused with its line and column, before any move."""

import numpy as np
import pytest

from service.errors import LimitError, ParseError
from service.toolpath.formats import read_toolpath
from service.toolpath.formats.macros import needs_expansion
from tests.helpers.rs274 import canonical_ends, needs_rs274

LINUXCNC = """%
o<square> sub
  #<side> = #1
  G91 G1 X#<side> F200
  Y#<side>
  X-#<side>
  Y-#<side>
  G90
o<square> endsub
o200 sub
  o201 if [#1 GT 2]
    G1 X[#1*3] Y0
  o201 elseif [#1 EQ 2]
    G2 X50 Y50 R40
  o201 else
    G1 X-5 Y-5
  o201 endif
o200 endsub
G21 G90 G17
G0 X0 Y0 Z5
G1 Z0 F100
#<_n> = 0
o100 while [#<_n> LT 3]
  o<square> call [5 + #<_n>]
  #<_n> = [#<_n> + 1]
o100 endwhile
o101 repeat [2]
  G1 X[10*SIN[30]] Y[2**3]
o101 endrepeat
o102 do
  #<_n> = [#<_n> - 1]
  o200 call [#<_n>]
  o103 if [#<_n> EQ 1]
    o102 break
  o103 endif
o102 while [#<_n> GT 0]
#1 = 7
#2 = [#1 MOD 4] #3 = [ABS[-2.5] + ROUND[1.5] + FIX[2.7] + FUP[2.1]]
G1 X#2 Y#3 Z[ATAN[1]/[1]]
M2
%
"""


@needs_rs274
def test_linuxcnc_subs_loops_and_parameters_run_as_rs274_runs_them(tmp_path):
    theirs = canonical_ends(LINUXCNC, tmp_path)
    path = read_toolpath(LINUXCNC.encode(), format="gcode", dialect="linuxcnc")
    k = 0
    for end in theirs:  # each move's end among our points, in order (ours has the arc's chords too)
        d = np.abs(path.points[k:] - end).max(axis=1)
        assert (d <= 5.01e-5).any(), (end, path.points[k])
        k += int(np.argmax(d <= 5.01e-5))
    assert k == len(path.points) - 1 and len(theirs) == 19
    # each point says the line it was programmed on: the square's moves are the sub's lines
    assert set(path.line[2:6].tolist()) <= {4, 5, 6, 7}


FANUC = """%
O1000 (MAIN)
G21 G90 G17
#100=5.
#101=[#100*2+SIN[30]]
G0 X#100 Y-#101 Z5.
#1=0
WHILE [#1 LT 3] DO 1
G1 X[#1*10] F100.
#1=#1+1
END 1
IF [#1 EQ 3] GOTO 50
G1 X999.
N50 M98 P2000 L2
IF [#100 GT 1] THEN #102=2
G65 P3000 A1. B#102 X-3.
G0 Z10. M97 P80
M30
N80 G0 X0 Y0
M99
O2000 (STEP)
G91 G1 X1.
G90
M99
O3000 (POINT)
G1 X#1 Y#2 Z#24
M99
%
"""
BY_HAND = """%
O1000 (MAIN)
G21 G90 G17
G0 X5. Y-10.5 Z5.
G1 X0 F100.
G1 X10
G1 X20
G91 G1 X1.
G90
G91 G1 X1.
G90
G1 X1. Y2. Z-3.
G0 Z10.
G0 X0 Y0
M30
%
"""


def test_fanuc_macro_b_and_subprograms_read_as_the_moves_by_hand():
    ours = read_toolpath(FANUC.encode(), format="gcode", dialect="fanuc")
    hand = read_toolpath(BY_HAND.encode(), format="gcode", dialect="fanuc")
    assert np.array_equal(ours.points, hand.points)
    assert ours.program == "1000 (MAIN)"
    # the points carry the lines they were programmed on: the subprogram's X1. is line 22
    assert ours.line.tolist() == [6, 9, 9, 9, 22, 22, 26, 17, 19]


def test_a_plain_program_is_not_expanded():
    """The expander runs only where the text needs it: a CAM post's plain program keeps the
    reader's fast path."""
    assert not needs_expansion("%\nO1001 (PART)\nG21 G90\nN10 G0 X1 Y2 Z3\nG1 X5 F100\nM30\n%\n")
    assert needs_expansion("#1=2\n") and needs_expansion("M98 P10\n") and needs_expansion("o100 sub\n")


@pytest.mark.parametrize(
    "program, code, line",
    [
        ("G21\nG0 X0 Y0 Z0\nG1 X#5 F100\n", "variable-undefined", 3),
        ("G21\n#1=1/[2-2]\n", "division-by-zero", 2),
        ("G21\nM98 P9999\nM30\n", "subprogram-missing", 2),
        ("G21\no<nowhere> call\n", "subprogram-missing", 2),
        ("G21\nO0001\nM98 P1\nM99\n", "subprogram", 2),  # the main program runs into O1
        ("O0001\nG21\nM98 P2\nM30\nO0002\nM98 P2\nM99\n", "recursion", 6),
        ("G21\no1 sub\no1 call\no1 endsub\no1 call\nM2\n", "recursion", 3),
        ("G21\nG0 X0 Y0 Z0\nM99\n", "subprogram", 3),  # M99 in the main program: it would repeat forever
        ("G21\nGOTO 77\n", "goto", 2),
        ("G21\nEND 1\n", "loop", 2),
        ("G21\nWHILE [1 EQ 1] DO 1\n", "loop", 2),
        ("G21\no5 if [1]\nG0 X0\n", "o-word", 2),
        ("G21\n#1=SQRT[-1]\n", "expression", 2),
        ("G21\n#1=[1+\n", "expression", 2),
        ("G21\n#0=1\n", "variable", 2),
    ],
)
def test_what_the_control_could_not_run_is_refused_at_its_line(program, code, line):
    with pytest.raises(ParseError) as e:
        read_toolpath(program.encode(), format="gcode")
    assert (e.value.issues[0].code, e.value.issues[0].line) == (code, line), e.value.issues


def test_an_endless_loop_is_refused_within_its_budget():
    """A 40-byte loop that never ends: refused with its line once the program has run the
    budget of blocks a file of its size may run, not run until the memory is gone."""
    with pytest.raises(LimitError) as e:
        read_toolpath(b"G21\n#1=0\nWHILE [1 EQ 1] DO 1\n#1=#1+1\nEND 1\n", format="gcode")
    assert e.value.limit == "max_statements" and e.value.line in (3, 4, 5)
    # and a loop that makes moves stops at the points the file may make
    with pytest.raises(LimitError) as e:
        read_toolpath(b"G21\nG0 X0 Y0 Z0\nN1 G1 X1 F100\nX0\nGOTO 1\n", format="gcode")
    assert e.value.limit in ("points_per_byte", "max_statements")
