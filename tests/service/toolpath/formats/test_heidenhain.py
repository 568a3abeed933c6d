"""Heidenhain conversational programs as TNC posts write them (written here, in the style of
NX's and hyperMILL's posts): each construct read as it means, closed-form checks of arcs and
drilling cycles, what stays refused, and a round trip through the writer."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.errors import ParseError
from service.toolpath.formats import detect_format, read_toolpath
from service.toolpath.formats.heidenhain_text import write_heidenhain
from service.toolpath.model import Toolpath

HEAD = "0 BEGIN PGM TEST MM\n1 BLK FORM 0.1 Z X+0 Y+0 Z-40\n2 BLK FORM 0.2 X+200 Y+200 Z+0\n3 TOOL CALL 1 Z S8000\n"


def read(body: str, end: str = "99 END PGM TEST MM\n"):
    return read_toolpath((HEAD + body + end).encode(), format="heidenhain")


def line_of(body: str, needle: str) -> int:
    """The file line (as the toolpath records it) of the first line of body holding needle."""
    return (HEAD + body).split("\n").index(next(ln for ln in (HEAD + body).split("\n") if needle in ln)) + 1


def refused(body: str):
    with pytest.raises(ParseError) as e:
        read(body)
    return e.value.issues[0]


def test_detected_and_read_with_feeds_rapids_and_comments():
    text = HEAD + (
        "; a comment line\n4 * - JOB 1\n5 FN 0:Q2=300 ; Z FEED\n6 L X+10 Y+20 R0 FMAX M3\n"
        "7 L Z+5 R0 F MAX\n8 L Z+0 FQ2\n9 L IX+10 F1200\n10 L Y+30\n11 M30\n12 END PGM TEST MM\n"
    )
    assert detect_format(text) == "heidenhain"
    tp = read_toolpath(text.encode())
    assert tp.program == "TEST" and tp.source_format == "heidenhain"
    assert np.allclose(tp.points, [[10, 20, 5], [10, 20, 0], [20, 20, 0], [20, 30, 0]])
    assert list(tp.rapid) == [True, False, False, False]  # FMAX is for its block only
    assert list(tp.feed[1:]) == [300, 1200, 1200]


def test_arcs_about_cc_by_radius_and_polar():
    body = (
        "4 L X+10 Y+0 Z+0 R0 FMAX\n5 CC X+0 Y+0\n6 C X+0 Y+10 DR+ F500\n"
        "7 CR X-10 Y+0 R+10 DR+\n8 CP IPA-90 IZ-2 DR-\n9 LP PR+5 PA+0\n"
    )
    tp = read(body)
    on6, on7, on8 = (tp.points[tp.line == line_of(body, k)] for k in ("6 C", "7 CR", "8 CP"))
    for arc in (on6, on7):
        assert np.allclose(np.hypot(arc[:, 0], arc[:, 1]), 10, atol=1e-9)
    assert np.allclose(on6[-1], [0, 10, 0]) and np.allclose(on7[-1], [-10, 0, 0])
    # CP: a helix down 2 mm over -90 deg from (-10, 0), clockwise: to (0, 10)
    assert np.allclose(on8[-1], [0, 10, -2]) and np.all(np.diff(on8[:, 2]) <= 1e-12)
    assert np.allclose(tp.points[-1], [5, 0, -2])


def test_m91_m92_leave_the_axes_unknown_and_the_path_resumes():
    body = (
        "4 L X+0 Y+0 Z+50 R0 FMAX\n5 L Z+0 F300\n6 L Z+0 R0 FMAX M92\n7 L X+50 Y+50 R0 FMAX\n"
        "8 L Z+10 R0 FMAX\n9 L Z+0 F300\n"
    )
    tp = read(body)
    assert not (tp.line == line_of(body, "M92")).any() and not (tp.line == line_of(body, "7 L")).any()
    i = int(np.nonzero(tp.line == line_of(body, "8 L"))[0][0])
    assert tp.breaks[i] and np.allclose(tp.points[i], [50, 50, 10])
    assert any("resumes" in w for w in tp.warnings)


def test_drilling_cycle_200_and_203_expand_to_their_moves():
    cyc200 = (
        "4 L X+10 Y+10 Z+50 R0 FMAX\n5 CYCL DEF 200 DRILLING~\n  Q200=2 ;SET-UP CLEARANCE~\n"
        "  Q201=-9 ;DEPTH~\n  Q206=150 ;FEED~\n  Q202=3 ;PLUNGING DEPTH~\n  Q210=0 ;DWELL~\n"
        "  Q203=+0 ;SURFACE~\n  Q204=20 ;2ND SET-UP CLEARANCE~\n  Q211=0 ;DWELL AT BOTTOM\n"
        "6 L X+20 Y+10 R0 FMAX M99\n"
    )
    tp = read(cyc200)
    z = tp.points[tp.line == line_of(cyc200, "M99")][:, 2]
    # to the hole at 50, set-up clearance 2, peck to -3, out to 2, down to 2 above -3, to -6, …, -9, out, to 20
    assert list(np.round(z, 9)) == [50, 2, -3, 2, -1, -6, 2, -4, -9, 2, 20]
    feeds = tp.rapid[tp.line == line_of(cyc200, "M99")]
    assert [bool(r) for r in feeds] == [True, True, False, True, True, False, True, True, False, True, True]
    cyc203 = cyc200.replace("CYCL DEF 200 DRILLING~", "CYCL DEF 203 UNIVERSAL DRILLING~").replace(
        "  Q211=0 ;DWELL AT BOTTOM\n",
        "  Q211=0 ;DWELL~\n  Q212=0 ;DECREMENT~\n  Q213=2 ;BREAKS~\n"
        "  Q205=1 ;MIN~\n  Q208=2000 ;RETRACTION~\n  Q256=0.2 ;CHIP BREAKING\n",
    )
    z = read(cyc203).points[:, 2]
    # chip breaking: back 0.2 after the 1st peck, a full retract after the 2nd break
    assert list(np.round(z[2:], 9)) == [2, -3, -2.8, -6, 2, -4, -9, 2, 20]


def test_corners_rounded_chamfered_and_a_tangential_arc():
    body = "4 L X+0 Y+0 Z+0 R0 F100\n5 L X+10\n6 RND R2\n7 L Y+10\n8 CHF 1\n9 L X+0\n10 CT X-5 Y+5\n"
    tp = read(body)
    rnd = tp.points[tp.line == line_of(body, "RND")]
    # the first line now ends at (8, 0), the rounding of radius 2 about (8, 2) ends at (10, 2)
    assert np.allclose(tp.points[tp.line == line_of(body, "5 L")][-1], [8, 0, 0])
    assert np.allclose(np.hypot(rnd[:, 0] - 8, rnd[:, 1] - 2), 2) and np.allclose(rnd[-1], [10, 2, 0])
    assert np.allclose(tp.points[tp.line == line_of(body, "7 L")][-1], [10, 9, 0])  # shortened by the chamfer
    assert np.allclose(tp.points[tp.line == line_of(body, "CHF")][-1], [9, 10, 0])
    ct = tp.points[tp.line == line_of(body, "CT")]
    # tangent to the line along -X at (0, 10), through (-5, 5): the circle of radius 5 about (0, 5)
    assert np.allclose(np.hypot(ct[:, 0], ct[:, 1] - 5), 5) and np.allclose(ct[-1], [-5, 5, 0])


def test_datum_shift_labels_and_an_untilted_plane():
    tp = read(
        "4 CYCL DEF 7.0 DATUM SHIFT\n5 CYCL DEF 7.1 X+100\n6 CYCL DEF 7.2 Y+50\n7 PLANE RESET STAY\n"
        "8 L X+0 Y+0 Z+10 R0 FMAX\n9 CALL LBL 1 REP 2\n10 M30\n11 LBL 1\n12 L IX+5 F100\n13 LBL 0\n"
    )
    assert np.allclose(tp.points[0], [100, 50, 10])
    assert np.allclose(tp.points[:, 0], [100, 105, 110, 115])  # the label run three times, not at its definition


@pytest.mark.parametrize(
    "body, code",
    [
        ("4 L X+0 Y+0 Z+0 RL F100\n", "cutter-compensation"),
        ("4 L A-90 FMAX\n", "rotary-axis"),
        ("4 CYCL DEF 19.0 TILT\n5 CYCL DEF 19.1 A-90\n", "five-axis"),
        ("4 PLANE SPATIAL SPA+30 SPB+0 SPC+0 STAY\n", "five-axis"),
        ("4 FN 1: Q1 = +2 + +3\n", "variable"),
        ("4 CYCL DEF 252 CIRCULAR POCKET\n", "canned-cycle"),
        ("4 CALL PGM OTHER.H\n", "subprogram"),
        ("4 L X+0 Y+0 Z+0 R0 FMAX\n5 M128\n", "five-axis"),
        ("4 L X+0 Y+0 Z+0 R0 FMAX\n5 CC X+0 Y+5\n6 L X+5 Y+5 F100\n7 RND R1\n8 C X+0 Y+10 DR+\n", "unsupported-block"),
        ("4 L X+0 Y+0 Z+0 R0 F100\n5 L X+2\n6 RND R5\n7 L Y+10\n", "corner-size"),  # does not fit the 2 mm line
        ("4 L X+0 Y+0 Z+0 R0 F100\n5 FL X+2\n", "unsupported-block"),
        ("4 L X+0 Y+0 Z+0 R0 F100 M99\n", "canned-cycle"),
    ],
)
def test_what_stays_refused(body, code):
    assert refused(body).code == code


def test_a_program_must_begin_with_begin_pgm():
    with pytest.raises(ParseError) as e:
        read_toolpath(b"1 L X+0 Y+0 Z+0 R0 FMAX\n", format="heidenhain")
    assert e.value.issues[0].code == "units-missing"


coords = st.floats(min_value=-500, max_value=500, allow_nan=False).map(lambda v: round(v, 4))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(coords, coords, coords, st.booleans()), min_size=1, max_size=40))
def test_write_then_read_gives_the_same_path(moves):
    pts = np.array([m[:3] for m in moves], float)
    n = len(pts)
    rapid = np.array([m[3] for m in moves])
    tp = Toolpath(pts, rapid, np.where(rapid, np.nan, 800.0), np.arange(1, n + 1), np.zeros(n, bool))
    back = read_toolpath(write_heidenhain(tp).encode(), format="heidenhain")
    assert np.allclose(back.points, pts, atol=1e-9)
    assert list(back.rapid[1:]) == list(rapid[1:]) and back.rapid[0]  # the first point is reached by FMAX
