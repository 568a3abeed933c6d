"""G-code as CAM posts write it: each construct read as it means, positive and negative, per
dialect. The programs are written here, in the style of the posts (Fusion, NX, Mastercam,
FreeCAD); none is copied from one."""

import numpy as np
import pytest

from service.errors import ParseError
from service.toolpath.formats import read_toolpath
from service.toolpath.formats.dialects import detect_dialect

FANUC_HEAD = "%\nO1001 (DOME FINISH)\n(T1 D=10. CR=5. - BALL END MILL)\nN10 G90 G94 G17 G49 G40 G80\nN15 G21\n"
FANUC_TAIL = "N900 M09\nN905 G28 G91 Z0.\nN910 G90\nN915 G49\nN920 M30\n%\n"


def read(text: str, **kw):
    return read_toolpath(text.encode(), format="gcode", **kw)


def refused(text: str, **kw):
    with pytest.raises(ParseError) as e:
        read(text, **kw)
    return e.value.issues


def fusion_fanuc(body: str) -> str:
    return (
        FANUC_HEAD + "N20 G28 G91 Z0.\nN25 G90\nN30 T1 M06\nN35 S8000 M03\nN40 G54\nN45 M08\n"
        "N50 G00 X10. Y20.\nN55 G43 Z15. H01\n" + body + FANUC_TAIL
    )


def test_a_fusion_style_fanuc_program_reads_whole():
    tp = read(
        fusion_fanuc("N60 G00 Z5.\nN65 G01 Z0. F300.\nN70 X30. F1200.\nN75 G03 X40. Y30. I0. J10.\nN80 G00 Z15.\n")
    )
    assert tp.program == "1001 (DOME FINISH)" and tp.dialect == "fanuc"
    # the path starts where G43 makes every axis known, and ends at the retract before G28
    assert tp.line[0] == 13 and np.allclose(tp.points[0], [10, 20, 15])
    assert np.allclose(tp.points[-1], [40, 30, 15])
    assert any("line 13: the path starts here" in w for w in tp.warnings)


def test_g28_leaves_the_axes_it_names_unknown_and_the_path_resumes():
    prog = fusion_fanuc(
        "N60 G01 Z0. F300.\nN65 X30.\nN70 G28 G91 Z0.\nN75 G90\nN80 G00 X50. Y50.\nN85 G43 Z10. H01\nN90 G01 Z0.\n"
    )
    tp = read(prog)
    # the intermediate point of G28 (here: where the tool is) is a rapid; the move home is not a move of ours
    (g28,) = np.nonzero(tp.line == 16)[0]
    assert tp.rapid[g28] and np.allclose(tp.points[g28], [30, 20, 0])
    resumed = int(np.nonzero(tp.line == 19)[0][0])  # N85: the first block that knows Z again
    assert tp.breaks[resumed] and np.allclose(tp.points[resumed], [50, 50, 10])
    assert not (tp.line == 18).any()  # N80 moves X and Y only while Z is unknown: no segment
    assert any("resumes" in w for w in tp.warnings)


def test_g53_is_a_machine_move_and_a_feed_from_an_unknown_position_waits():
    prog = "%\nG90 G17\nG21\nG53 G0 Z0.\nG54\nG1 X88. Y-42. F5000.\nG0 G43 Z15. H2\nG1 Z1. F500.\nX80.\nM30\n%\n"
    tp = read(prog, dialect="haas")
    assert tp.line[0] == 7 and np.allclose(tp.points[0], [88, -42, 15]) and tp.rapid[0]


def test_a_feed_without_the_length_offset_in_a_program_that_uses_it_is_refused():
    prog = "G21 G90\nG0 X0 Y0 Z10\nG1 Z0 F100\nX10\nG43 Z10 H1\nG1 X20\n"
    (issue,) = refused(prog)
    assert (issue.code, issue.line) == ("no-length-offset", 3)
    # and a program that never uses G43 programs the tip directly: accepted
    assert len(read("G21 G90\nG0 X0 Y0 Z10\nG1 Z0 F100\nX10\n")) == 3


def test_g43_needs_its_h_and_h_alone_is_refused():
    assert refused("G21 G90\nG0 X0 Y0 Z5\nG43 Z5\n")[0].code == "tool-length-offset"
    assert refused("G21 G90\nG0 X0 Y0 Z5 H1\n")[0].code == "unsupported-word"
    read("G21 G90\nT1 M6 D1 H1\nG0 X0 Y0\nG43 Z5 H1\nG1 Z0 F100\n")  # registers named with the tool


@pytest.mark.parametrize(
    "program, code, line",
    [
        ("G21 G90\nG0 X0 Y0 Z5\nG81 X1 Y1 Z-1\n", "canned-cycle", 3),  # no R
        ("G21 G90\nG0 X0 Y0 Z5\nG83 X1 Y1 R1 Z-1\n", "canned-cycle", 3),  # no Q
        ("G21 G90\nG0 X0 Y0 Z5\nG83 X1 Y1 R1 Z-1 Q0\n", "canned-cycle", 3),
        ("G21 G90\nG0 X0 Y0 Z5\nG81 X1 Y1 R1 Z2\n", "canned-cycle", 3),  # bottom above R
        ("G21 G90\nG0 X0 Y0 Z5\nG18 G81 X1 Y1 R1 Z-1\n", "canned-cycle", 3),
        ("G21 G90\nG81 X1 Y1 R1 Z-1\n", "position-unknown", 2),
        ("G21 G90\nG0 X0 Y0 Z5\nG81 X1 Y1 R1 Z-1 L2\n", "canned-cycle", 3),  # Fanuc repeats by K
        ("G21 G90\nG0 X0 Y0 Z5\nG87 X1 Y1 R1 Z-1\n", "canned-cycle", 3),
    ],
)
def test_canned_cycle_rejects(program, code, line):
    issue = refused(program, dialect="fanuc")[0]
    assert (issue.code, issue.line) == (code, line), issue


def test_canned_cycles_by_dialect():
    prog = "G21 G90\nG0 X0 Y0 Z10\nG81 X5 Y5 R2 Z-3 F100 {rep}\nG80\n"
    fanuc = read(prog.format(rep="K2"), dialect="fanuc")
    linux = read(prog.format(rep="L2"), dialect="linuxcnc")
    # Fanuc retracts to the initial level by default, LinuxCNC to R; repeats in G90 drill the hole again
    assert fanuc.points[:, 2].max() == 10 and np.isclose(fanuc.points[-1, 2], 10)
    assert np.isclose(linux.points[-1, 2], 2)
    assert (fanuc.points[:, 2] == -3).sum() == 2 and (linux.points[:, 2] == -3).sum() == 2
    assert refused(prog.format(rep="K2"), dialect="linuxcnc")[0].code == "canned-cycle"
    # G76 is fine boring on Fanuc (straight out), threading on LinuxCNC (refused)
    boring = "G21 G90\nG0 X0 Y0 Z10\nG76 X5 Y5 R2 Z-3 Q0.1 P0.5 F100\nG80\n"
    tp = read(boring, dialect="fanuc")
    assert np.isclose(tp.points[:, 2].min(), -3) and np.isclose(tp.points[-1, 2], 10)
    assert refused(boring, dialect="linuxcnc")[0].code == "unsupported-code"


def test_g80_has_its_own_group_on_fanuc_and_is_a_motion_code_on_linuxcnc():
    prog = "G21\nG00 G40 G80 G90\nG0 X0 Y0 Z5\nG1 Z0 F100\n"
    read(prog, dialect="fanuc")
    assert refused(prog, dialect="linuxcnc")[0].code == "modal-group"
    # after G80 the Fanuc group-01 mode goes on; on LinuxCNC there is no motion mode left
    after = "G21 G90\nG0 X0 Y0 Z10\nG81 X5 Y5 R2 Z-3 F100\nG80\nZ20\n"
    assert np.isclose(read(after, dialect="fanuc").points[-1, 2], 20)
    assert refused(after, dialect="linuxcnc")[0].code == "no-motion-mode"


def test_program_numbers_and_where_an_o_word_is_refused():
    assert read("O0000(T)\nG21 G90\nG0 X0 Y0 Z5\n").program == "0000 (T)"
    assert read(":1234 (PROGRAM)\nG21 G90\nG0 X0 Y0 Z5\n").program == "1234 (PROGRAM)"
    assert refused("G21 G90\nG0 X0 Y0 Z5\nO2000\n")[0].code == "subprogram"
    assert refused("G21 G90\nG0 X0 Y0 Z5\nM98 P2000\n")[0].code == "subprogram-missing"


def test_a_rotary_axis_held_at_zero_is_the_setup_and_one_that_moves_is_refused():
    read("G21 G90\nG0 A0. X0 Y0 Z5\nG53 G0 A-0\nG1 Z0 F100\n")
    (issue,) = refused("G21 G90\nG0 A0. X0 Y0 Z5\nG1 X5 A36.4 F100\n")
    assert (issue.code, issue.line, issue.column) == ("rotary-axis", 3, 7)


def test_settings_without_geometry_are_warned_and_k0_on_a_g17_arc_is_accepted():
    tp = read("G21 G90\nG187 P2\nG05.1 Q1\nG0 X0 Y0 Z5\nM45\nG1 Z0 F100\nG2 X10 Y0 I5 J0 K0\n", dialect="haas")
    assert any("G187" in w and "G5.1" in w and "M45" in w for w in tp.warnings)
    assert refused("G21 G90\nG187 P2\nG0 X0 Y0 Z5\n", dialect="linuxcnc")[0].code == "unsupported-code"
    assert refused("G21 G90\nG0 X0 Y0 Z5\nG17 G2 X10 Y0 I5 J0 K1\n")[0].code == "arc-plane"


def test_a_refused_block_carries_the_modal_state_on():
    # G41 is refused (no radius for it), its G1 and coordinates still apply: the blocks after it are fine
    prog = "G21 G90\nG0 X0 Y0 Z5\nG41 G1 X10 Y0 F100\nX20\nY10\nG40\n"
    issues = refused(prog)
    assert [(i.code, i.line) for i in issues] == [("compensation-radius", 3)]


@pytest.mark.parametrize(
    "text, dialect",
    [
        ("O1001\nG21\n", "fanuc"),
        ("G21\nG187 P3\n", "haas"),
        ("G21\no100 sub\n", "linuxcnc"),
        ("(MACH3 post)\nG21\n", "mach3"),
        ("$H\nG21\n", "grbl"),
        ("G21\nG0 X0\n", "fanuc"),
    ],
)
def test_dialect_detection(text, dialect):
    assert detect_dialect(text) == dialect


def test_an_unknown_dialect_is_a_parameter_error():
    from service.errors import ParameterError

    with pytest.raises(ParameterError) as e:
        read("G21\nG0 X0 Y0 Z0\n", dialect="okuma")
    assert e.value.param == "dialect"


# ---------------------------------------------------------------------------- Sinumerik

SINUMERIK = (
    'MSG(" AUTHOR: TEST ")\nN10 G54 G40 G90\nN20 G0 G53 Z0 D0\nN30 T1 D1\nN40 MSG("BALL 10")\nN50 M6\n'
    "N60 G0 G17 G90 X10 Y20 G54 S900 M3\nN70 Z50 M8\nN80 G1 G642 Z0 F150 ; finishing\nN90 X30\n"
)


def test_a_sinumerik_program_reads_with_its_own_words():
    tp = read("N5 G71\n" + SINUMERIK + "N100 G53 Z0 D0 M9\nN110 M30\n")
    assert tp.dialect == "sinumerik"
    assert np.allclose(tp.points[0], [10, 20, 50]) and np.allclose(tp.points[-1], [30, 20, 0])


def test_sinumerik_frames_supa_and_per_word_modes():
    prog = (
        "G71 G90\nT1 D1\nG0 X0 Y0 Z10\nTRANS X100 Y50\nG1 X0 Y0 Z0 F100\nATRANS X10\nX0\n"
        "TRANS\nX=IC(5) Y=AC(2)\nSUPA G0 Z0\nG0 X1 Y1 Z5\nCYCLE832(0.01,_FINISH,1)\n"
    )
    tp = read(prog, dialect="sinumerik")
    assert np.allclose(tp.points[1], [100, 50, 0])  # TRANS shifts the absolute coordinates
    assert np.allclose(tp.points[2], [110, 50, 0])  # ATRANS adds to it
    assert np.allclose(tp.points[3], [115, 2, 0])  # X incremental from 110, Y absolute, no frame
    resumed = int(np.nonzero(tp.line == 11)[0][0])  # SUPA made Z unknown; the next full position resumes
    assert tp.breaks[resumed] and any("CYCLE832" in w for w in tp.warnings)
    # the inch words too
    assert np.allclose(read("G70 G90\nG0 X1 Y0 Z0\n", dialect="sinumerik").points[0], [25.4, 0, 0])


@pytest.mark.parametrize(
    "line, code",
    [
        ("TRAORI", "five-axis"),
        ("R1=5", "variable"),
        ("ROT Z30", "transform"),
        ("ATRANS X5 AR30", "transform"),
        ("CIP X10 Y10 I1=5 J1=5", "arc-centre-missing"),  # K1 missing
        ("CIP X10 Y0 I1=5 J1=0 K1=5", "arc-radius"),  # three points on a line
        ("G81 X1 Y1 R1 Z-1", "unsupported-code"),
    ],
)
def test_what_sinumerik_refuses(line, code):
    issue = refused(f"G71 G90\nT1 D1\nG0 X0 Y0 Z5\n{line}\n", dialect="sinumerik")[0]
    assert (issue.code, issue.line) == (code, 4)


def test_sinumerik_arcs_by_cr():
    tp = read("G71 G90\nT1 D1\nG0 X0 Y0 Z0\nG2 X10 Y0 CR=5 F100\n", dialect="sinumerik")
    arc = tp.points[tp.line == 4]
    assert np.allclose(np.hypot(arc[:, 0] - 5, arc[:, 1]), 5) and np.allclose(arc[-1], [10, 0, 0])
    assert refused("G71 G90\nT1 D1\nG0 X0 Y0 Z0\nG1 AP=30 RP=10\n", dialect="sinumerik")[0].code == "unsupported-word"


def test_sinumerik_cip_is_the_arc_through_its_intermediate_point():
    tp = read(
        "G71 G90\nT1 D1\nG0 X10 Y0 Z0\nCIP X-10 Y0 Z0 I1=0 J1=10 K1=0 F100\nCIP X0 Y-10 Z10 I1=0 J1=0 K1=10\n",
        dialect="sinumerik",
    )
    top = tp.points[tp.line == 4]
    assert np.allclose(np.hypot(top[:, 0], top[:, 1]), 10) and top[:, 1].min() > -1e-9  # through (0, 10)
    assert np.allclose(top[-1], [-10, 0, 0])
    # a circle in a tilted plane: its centre solved here from the three points, every chord point on it
    p0, p1, p2 = np.array([-10.0, 0, 0]), np.array([0.0, 0, 10]), np.array([0.0, -10, 10])
    n = np.cross(p1 - p0, p2 - p0)
    centre = np.linalg.solve(
        np.array([2 * (p1 - p0), 2 * (p2 - p0), n]), [p1 @ p1 - p0 @ p0, p2 @ p2 - p0 @ p0, n @ p0]
    )
    tilted = tp.points[tp.line == 5]
    assert np.allclose(np.linalg.norm(tilted - centre, axis=1), np.linalg.norm(p0 - centre))
    assert np.allclose((tilted - p0) @ n, 0) and np.allclose(tilted[-1], p2)


def holes(tp, line):
    sel = tp.line == line
    return [(*np.round(p, 9).tolist(), bool(r)) for p, r in zip(tp.points[sel], tp.rapid[sel], strict=True)]


SINU_DRILL = "G71 G90\nT4 D1\nM6\nG0 G17 X0 Y0 Z100\nZ50\n"


def test_sinumerik_mcall_drills_after_every_move_until_a_bare_mcall():
    # RTP 10, RFP 0, SDIS 2, DP -5: to the R plane 2, fed to -5, out to the retraction plane 10
    tp = read(SINU_DRILL + "MCALL CYCLE82(10,0,2,-5,,1)\nX10 F50\nY10\nMCALL\nX30\n", dialect="sinumerik")
    assert holes(tp, 6) == [] and holes(tp, 7)[1:] == [
        (10, 0, 50, True),
        (10, 0, 2, True),
        (10, 0, -5, False),
        (10, 0, 10, True),
    ]
    assert holes(tp, 8) == [(10, 10, 10, True), (10, 10, 10, True), (10, 10, 2, True), (10, 10, -5, False)] + [
        (10, 10, 10, True)
    ]
    assert holes(tp, 10) == [(30, 10, 10, True)]  # the modal call is off: a move and no hole
    # called once where the tool is, DPR (relative, it wins over DP) and TRANS's Z shift
    tp = read(SINU_DRILL + "TRANS Z-1\nG0 X5\nCYCLE81(10,0,0,-100,3)\nG0 X9\n", dialect="sinumerik")
    assert holes(tp, 8)[1:] == [(5, 0, -1, True), (5, 0, -4, False), (5, 0, 9, True)]
    assert holes(tp, 9) == [(9, 0, 9, True)]


def test_sinumerik_deep_hole_cycle83_pecks_with_degression():
    c = 0.254  # cycles.PECK_CLEARANCE
    # RTP 5, RFP 0, SDIS 1, DP -10, first depth FDPR 4 below RFP, DAM 1, VARI 1 (out to the R plane)
    tp = read(SINU_DRILL + "G0 X1\nCYCLE83(5,0,1,-10,,,4,1,,,1,1)\n", dialect="sinumerik")
    # pecks 5 (from the R plane 1 to -4), then 4, then 3 but to the bottom -10 at most
    expected = [(1, 0, 1, True), (1, 0, -4, False), (1, 0, 1, True), (1, 0, -4 + c, True), (1, 0, -8, False)]
    expected += [(1, 0, 1, True), (1, 0, -8 + c, True), (1, 0, -10, False), (1, 0, 5, True)]
    assert holes(tp, 7)[1:] == [(*np.round(np.array(m[:3], float), 9).tolist(), m[3]) for m in expected]
    # VARI 0: chip breaking backs off only
    tp = read(SINU_DRILL + "G0 X1\nCYCLE83(5,0,1,-6,,,4,0,,,1,0)\n", dialect="sinumerik")
    assert holes(tp, 7)[1:] == [(1, 0, 1, True), (1, 0, -4, False), (1, 0, round(-4 + c, 9), True)] + [
        (1, 0, -6, False),
        (1, 0, 5, True),
    ]


def test_sinumerik_tapping_and_boring_cycles_leave_the_hole_their_way():
    tap = read(SINU_DRILL + "G0 X1\nCYCLE84(5,0,1,-6,,,3,,1.25,0,500,500)\n", dialect="sinumerik")
    assert holes(tap, 7)[1:] == [(1, 0, 1, True), (1, 0, -6, False), (1, 0, 1, False), (1, 0, 5, True)]
    bore = read(SINU_DRILL + "G0 X1\nCYCLE86(5,0,1,-6,,,3,-.2,0,.2,0)\n", dialect="sinumerik")
    assert holes(bore, 7)[1:] == [(1, 0, 1, True), (1, 0, -6, False), (1, 0, 5, True)]
    ream = read(SINU_DRILL + "G0 X1\nCYCLE85(5,0,1,-6,,,100,200)\n", dialect="sinumerik")
    assert holes(ream, 7)[1:] == [(1, 0, 1, True), (1, 0, -6, False), (1, 0, 1, False), (1, 0, 5, True)]


@pytest.mark.parametrize(
    "call, code",
    [
        ("CYCLE90(-17,-17,,-36,,28,25,2,1000,2,0,72.415,-34)", "canned-cycle"),  # thread milling: not expanded
        ("CYCLE81(10,0,2)", "canned-cycle"),  # no depth
        ("CYCLE81(,0,2,-5)", "canned-cycle"),  # no RTP
        ("CYCLE81(R1,0,2,-5)", "canned-cycle"),  # an R parameter
        ("CYCLE81(10,0,2,5)", "canned-cycle"),  # the bottom above RFP
        ("CYCLE81(1,0,2,-5)", "canned-cycle"),  # RTP below RFP + SDIS
        ("CYCLE83(10,0,2,-5,,,,1,,,1,1)", "canned-cycle"),  # no first depth
        ("G18 CYCLE81(10,0,2,-5)", "canned-cycle"),  # not the G17 plane
    ],
)
def test_what_sinumerik_drilling_refuses(call, code):
    issue = refused(SINU_DRILL + call + "\n", dialect="sinumerik")[0]
    assert (issue.code, issue.line) == (code, 6)


def test_sinumerik_helix_turn_and_an_absolute_centre_per_word():
    # from (10, 0, 0): I=AC(0) J=AC(0) is the centre at the origin whatever the start; TURN=2 adds two
    # full turns before the arc to (0, 10): 2.25 turns counter-clockwise while Z falls by 9
    tp = read("G71 G90\nT1 D1\nG0 X10 Y0 Z0\nG3 X0 Y10 Z-9 I=AC(0) J=AC(0) TURN=2 F100\n", dialect="sinumerik")
    h = np.vstack([[10, 0, 0], tp.points[tp.line == 4]])
    assert np.allclose(np.hypot(h[:, 0], h[:, 1]), 10)
    angle = np.unwrap(np.arctan2(h[:, 1], h[:, 0]))
    assert angle[-1] == pytest.approx(2.25 * 2 * np.pi) and np.all(np.diff(angle) > 0)
    assert np.allclose(h[:, 2], -9 * angle / angle[-1])  # Z linear in the angle: one pitch all along
    assert np.allclose(h[-1], [0, 10, -9])
    # start = end with TURN=1: the full circle and one more
    tp = read("G71 G90\nT1 D1\nG0 X10 Y0 Z0\nG2 X10 Y0 Z-4 I=AC(0) J=AC(0) TURN=1 F100\n", dialect="sinumerik")
    h = np.vstack([[10, 0, 0], tp.points[tp.line == 4]])
    assert np.unwrap(np.arctan2(h[:, 1], h[:, 0]))[-1] == pytest.approx(-4 * np.pi)
    # a fractional TURN is refused on its line, and the block still ends where it says
    issues = refused(
        "G71 G90\nT1 D1\nG0 X10 Y0 Z0\nG2 X-10 Y0 I=AC(0) J=AC(0) TURN=.5 F100\nX-7 Y3 CR=3\n", dialect="sinumerik"
    )
    assert [(i.code, i.line) for i in issues] == [("arc-turns", 4)]


def test_sinumerik_d_is_its_length_offset():
    # D1 makes the coordinates the tip's; a feed with D0 in a program that uses D is refused
    assert (
        refused("G71 G90\nD0\nG0 X0 Y0 Z5\nG1 Z0 F100\nD1\nG1 X5\n", dialect="sinumerik")[0].code == "no-length-offset"
    )


def test_an_arc_whose_centre_disagrees_says_which_reading_fits():
    from_end = refused("G21 G90\nG0 X10 Y0 Z0\nG2 X0 Y-10 I0 J10 F100\n")[0]  # I J measured from the end
    assert from_end.code == "arc-radius-mismatch" and "from the end point" in from_end.message
    centre_abs = refused("G21 G90\nG0 X15 Y5 Z0\nG2 X5 Y-5 I5 J5 F100\n")[0]  # an absolute centre without G90.1
    assert "G90.1" in centre_abs.message


@pytest.mark.parametrize(
    "centre, ijk",
    [("I-10 J0", "start"), ("I0 J-10", "end"), ("I0 J0", "absolute")],  # the centre (0, 0) three ways
)
def test_arc_centres_are_measured_from_where_the_post_measures_them(centre, ijk):
    """A quarter circle from (10, 0) to (0, 10) about the origin, its centre written from the
    start (RS274), from the end point, or as the centre itself: the same arc when the request
    says which; without it, the message names the parameter that fixes it."""
    prog = f"G21 G90\nG0 X10 Y0 Z0\nG3 X0 Y10 {centre} F100\n"
    same = read("G21 G90\nG0 X10 Y0 Z0\nG3 X0 Y10 I-10 J0 F100\n").points
    got = read_toolpath(prog.encode(), format="gcode", ijk=ijk).points
    assert len(got) > 10 and np.abs(got - same).max() < 1e-12
    if ijk == "end":
        issue = refused(prog)[0]
        assert issue.code == "arc-radius-mismatch" and "give ijk=end" in issue.message


@pytest.mark.parametrize("mode", ["G05 P10000", "G05 P0", "G08 P1", "G05.1 Q1", "G15", "G50.1 X0 Y0"])
def test_fanucs_mode_words_are_settings_named_in_a_warning(mode):
    """High-speed and look-ahead modes, polar and mirror cancels: no geometry on a Fanuc (the
    warning names them); G50.1's axis words are its own, not a move."""
    tp = read(f"G21 G90\nG0 X0 Y0 Z5\n{mode}\nG1 X1 F100\n", dialect="fanuc")
    assert tp.points.tolist() == [[0, 0, 5], [1, 0, 5]]
    assert "taken as machine settings without geometry" in tp.warnings[-1]
    assert (
        refused(f"G21 G90\nG0 X0 Y0 Z5\n{mode}\n", dialect="linuxcnc")[0].code == "unsupported-code"
        or mode == "G05.1 Q1"
    )


@pytest.mark.parametrize("mode, code", [("G16", "transform"), ("G51.1 X0", "transform")])
def test_polar_coordinates_and_mirroring_are_refused(mode, code):
    assert refused(f"G21 G90\nG0 X0 Y0 Z5\n{mode}\n")[0].code == code
