"""Toolpath readers on files written as real posts write them, exact expected points, every
reject case of the spec, and property tests (round trip, no foreign exception)."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.errors import LimitError, ParameterError, ParseError
from service.toolpath.formats import detect_format, read_toolpath
from service.toolpath.formats.apt import write_apt
from service.toolpath.formats.gcode import write_gcode
from service.toolpath.formats.points import write_csv, write_json
from service.toolpath.model import Limits, Toolpath
from tests.helpers import DATA

TOL = 0.001


def read(name, **kw):
    return read_toolpath((DATA / name).read_bytes(), **kw)


def rows_of_line(tp, line):
    return tp.points[tp.line == line]


def assert_arc(tp, line, start, centre, radius, axes=(0, 1, 2), ccw=True, sweep=None, tol=TOL):
    """Every chord end of the arc on `line` lies on the exact circle (1e-9), the angle moves
    monotonically the right way, and each chord's sagitta is within the tolerance."""
    a, b, n = axes
    pts = np.vstack([start, rows_of_line(tp, line)])
    rel = pts[:, [a, b]] - np.asarray(centre)
    r = np.hypot(rel[:, 0], rel[:, 1])
    assert np.abs(r - radius).max() < 1e-9
    ang = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    d = np.diff(ang)
    assert (d > 0).all() if ccw else (d < 0).all()
    if sweep is not None:
        assert abs(ang[-1] - ang[0]) == pytest.approx(math.radians(sweep), abs=1e-9)
    sagitta = radius * (1 - np.cos(np.abs(d) / 2))
    assert sagitta.max() <= tol + 1e-12
    assert sagitta.max() > tol / 4  # and not needlessly fine


def test_fanuc_arcs_in_three_planes():
    tp = read("fanuc_arcs.nc")
    assert tp.source_format == "gcode" and tp.reference == "tip" and tp.source_units == "mm"
    np.testing.assert_allclose(rows_of_line(tp, 7), [[10, 20, 15]], atol=1e-9)  # N40
    np.testing.assert_allclose(rows_of_line(tp, 10), [[30, 20, 0]], atol=1e-9)  # N70
    assert tp.rapid[tp.line == 7].all() and not tp.rapid[tp.line == 10].any()
    assert tp.feed[tp.line == 10][0] == 1200
    assert_arc(tp, 11, [30, 20, 0], (30, 30), 10, ccw=True, sweep=90)  # N80 G3 I J
    assert_arc(tp, 12, [40, 30, 0], (30, 30), 10, ccw=True, sweep=90)  # N90 G3 R
    # N110 G18: plane (Z, X), G2 clockwise seen from +Y
    assert_arc(tp, 14, [20, 40, 0], (-5, 20), 5, axes=(2, 0, 1), ccw=False, sweep=90)
    assert np.allclose(rows_of_line(tp, 14)[:, 1], 40)
    # N120 G19: plane (Y, Z), G3 counter-clockwise seen from +X
    assert_arc(tp, 15, [15, 40, -5], (35, -5), 5, axes=(1, 2, 0), ccw=True, sweep=90)
    # N130 full circle: end = start with I J
    assert_arc(tp, 16, [15, 35, 0], (25, 35), 10, ccw=False, sweep=360)
    np.testing.assert_allclose(rows_of_line(tp, 17), [[20, 32.5, 0]], atol=1e-9)  # N140 G91
    np.testing.assert_allclose(tp.points[-1], [20, 32.5, 50], atol=1e-9)


def test_linuxcnc_style():
    tp = read("linuxcnc.ngc")
    np.testing.assert_allclose(tp.points[:3], [[0, 0, 10], [0, 0, 0.5], [20, 0, 0.5]], atol=1e-9)
    assert_arc(tp, 7, [20, 0, 0.5], (20, 10), 10, ccw=False, sweep=180)  # G90.1 absolute centre
    assert_arc(tp, 8, [20, 20, 0.5], (20, 30), 10, ccw=True, sweep=270)  # R < 0: the long way
    # helical: z moves linearly with the angle
    helix = np.vstack([[10, 30, 0.5], rows_of_line(tp, 10)])
    assert_arc(tp, 10, [10, 30, 0.5], (10, 20), 10, ccw=False, sweep=90)
    ang = np.unwrap(np.arctan2(helix[:, 1] - 20, helix[:, 0] - 10))
    np.testing.assert_allclose(helix[:, 2], 0.5 * (ang - ang[-1]) / (ang[0] - ang[-1]), atol=1e-9)


def test_nx_cldata():
    with pytest.raises(ParseError) as e:
        read("nx.cls")
    assert e.value.issues[0].code == "apt-units-missing"  # NX CLSF does not say its units
    tp = read("nx.cls", units="mm")
    assert tp.source_format == "apt" and tp.tool_radius == 5.0 and tp.reference == "tip"
    np.testing.assert_allclose(tp.points[:3], [[10, 20, 50], [10, 20, 0], [30, 20, 0]], atol=1e-9)
    assert tp.rapid[0] and not tp.rapid[1]
    assert tp.feed[1] == 250 and tp.feed[2] == 1000
    lines = (DATA / "nx.cls").read_text().splitlines()
    l1 = lines.index("GOTO/40.0000,30.0000,0.0000") + 1
    l2 = lines.index("GOTO/30.0000,40.0000,0.0000") + 1
    assert_arc(tp, l1, [30, 20, 0], (30, 30), 10, ccw=True, sweep=90)
    assert_arc(tp, l2, [40, 30, 0], (30, 30), 10, ccw=True, sweep=90)
    np.testing.assert_allclose(tp.points[-1], [30, 40, 5], atol=1e-9)  # GODLTA


def test_catia_cldata():
    tp = read("catia.aptsource")
    assert tp.tool_radius == 5.0 and tp.source_units == "mm"
    np.testing.assert_allclose(tp.points[:4], [[0, 0, 100], [5, 5, 10], [5, 5, 0], [25, 5, 0]], atol=1e-9)
    lines = (DATA / "catia.aptsource").read_text().splitlines()
    end = next(i for i, ln in enumerate(lines) if ln.startswith("GOTO  / 25.00000, 15.00000")) + 1
    assert_arc(tp, end, [25, 5, 0], (25, 10), 5, ccw=True, sweep=180)
    np.testing.assert_allclose(tp.points[-1], [5, 15, 100], atol=1e-9)
    assert tp.rapid[-1]


def test_csv_and_json():
    tp = read("points.csv", units="mm", reference="tip")
    np.testing.assert_allclose(tp.points[2], [20, 0.5, 5.25], atol=1e-12)
    assert tp.breaks.tolist() == [True, False, False, True, False]
    tj = read("points.json")
    assert tj.reference == "center" and tj.source_units == "inch"
    np.testing.assert_allclose(tj.points[2], [50.8, 12.7, 31.75], atol=1e-12)  # inch -> mm
    assert tj.breaks.tolist() == [True, False, False, True, False]


def test_detection():
    assert detect_format((DATA / "fanuc_arcs.nc").read_text()) == "gcode"
    assert detect_format((DATA / "linuxcnc.ngc").read_text()) == "gcode"
    assert detect_format((DATA / "nx.cls").read_text()) == "apt"
    assert detect_format((DATA / "catia.aptsource").read_text()) == "apt"
    assert detect_format((DATA / "points.csv").read_text()) == "csv"
    assert detect_format((DATA / "points.json").read_text()) == "json"
    with pytest.raises(ParseError, match="ambiguous"):
        detect_format("G1 X0 Y0 Z0\nGOTO/1,2,3\n")
    with pytest.raises(ParseError, match="format-unknown"):
        detect_format("hello world\n")


G = "G21 G90\nG0 X0 Y0 Z5\n"
# (program, code, line) — every reject case of the spec, and a few more
GCODE_REJECTS = [
    (G + "G41 D1 X1\n", "compensation-radius", 3),  # D1 names no tool the request or a comment gives
    (G + "G42 X1\n", "compensation-radius", 3),  # no tool in the spindle
    (G + "G87 X1 Y1 Z-1 R1\n", "canned-cycle", 3),
    (G + "G83 X1\n", "canned-cycle", 3),
    (G + "G68 X0 Y0\n", "transform", 3),  # a rotation with no angle
    (G + "G51 X0 Y0 P2\n", "transform", 3),
    (G + "G52\n", "transform", 3),  # a shift of nothing
    (G + "G10 L2 P2 X10 R30\n", "transform", 3),  # a rotated system
    (G + "G54.1 P49 X1\n", "work-offset", 3),
    (G + "O1000\n", "subprogram", 3),
    (G + "M98 P100\n", "subprogram-missing", 3),  # O100 is not in the file
    (G + "M99\n", "subprogram", 3),
    (G + "G1 X#1 F100\n", "variable-undefined", 3),  # #1 never set
    (G + "G1 X#1\n", "variable-undefined", 3),
    (G + "G1 A10\n", "rotary-axis", 3),
    (G + "G1 X1 B5\n", "rotary-axis", 3),
    (G + "G1 C5\n", "rotary-axis", 3),
    (G + "G93 G1 X1 F2\n", "inverse-time", 3),
    (G + "G1 X1 X2\n", "repeated-word", 3),
    (G + "G0 G1 X1\n", "modal-group", 3),
    (G + "G90 G91 X1\n", "modal-group", 3),
    (G + "G20 G21\n", "modal-group", 3),
    (G + "M3 M5\n", "modal-group", 3),
    (G + "G1 X\n", "missing-number", 3),
    (G + "G1 XNAN\n", "missing-number", 3),
    (G + "G1 X1e5\n", "bad-number", 3),
    (G + "G1 X12345678901\n", "number-range", 3),
    (G + "G1 X" + "1" * 300 + "\n", "line-too-long", 3),
    (G + "G1 (unclosed\n", "unclosed-comment", 3),
    ("%\n" + G, "unclosed-percent", 3),
    ("G0 X0 Y0 Z0\n", "units-missing", 1),
    (G + "G2 X10 Y0 I3 J0\n", "arc-radius-mismatch", 3),
    (G + "G2 X10 Y0\n", "arc-centre-missing", 3),
    (G + "G2 X10 Y0 R2\n", "arc-radius", 3),
    (G + "G2 X0 Y0 R5\n", "arc-full-circle-r", 3),
    (G + "G17 G2 X10 Y0 K5\n", "arc-plane", 3),
    (G + "G1 X1 I2\n", "arc-word-without-arc", 3),
    (G + "G43 Z5\n", "tool-length-offset", 3),
    (G + "G55 X1\n", "work-offset", 3),  # its offset neither in the file nor in the request
    (G + "G1 X1.2.3\n", "unexpected-character", 3),
    (G + "G1 X1 @\n", "unexpected-character", 3),
    (G + "/G1 X5\n", "block-delete", 3),
    (G + "M30\nG1 X5\n", "after-end", 4),
    ("G21 G91\nG1 X1\n", "position-unknown", 2),
    ("G21 G90\nG1 X1 Y1\n", "no-motion", 2),
    (G + "G1 X5 F-10\n", "bad-feed", 3),
    ("G21\nX5 Y5 Z5\n", "no-motion-mode", 2),
    ("G21\n", "no-motion", 1),
]


@pytest.mark.parametrize("program, code, line", GCODE_REJECTS, ids=[c for _, c, _ in GCODE_REJECTS])
def test_gcode_rejects(program, code, line):
    with pytest.raises(ParseError) as e:
        read_toolpath(program.encode(), format="gcode")
    issue = e.value.issues[0]
    assert (issue.code, issue.line) == (code, line), issue
    assert issue.column >= 1 and issue.message


def test_gcode_reject_column_points_at_the_word():
    with pytest.raises(ParseError) as e:
        read_toolpath(b"G21 G90\nG0 X0 Y0 Z5\nN30 G1 X1 A10\n", format="gcode")
    assert e.value.issues[0].column == 11


@pytest.mark.parametrize(
    "data, code",
    [
        (b"G21\nG0 X0 Y0 Z0\x00\n", "nul-byte"),
        (b"G21\nG0 X0 Y0 Z0 (\xe9t\xe9)\n", "encoding"),
        (b"G21\rG0 X0\r", "bare-cr"),
    ],
)
def test_bytes_rejects(data, code):
    with pytest.raises(ParseError) as e:
        read_toolpath(data, format="gcode")
    assert e.value.issues[0].code == code and e.value.issues[0].line == 1 + (code != "bare-cr")


def test_units_from_the_request_and_conflicts():
    tp = read_toolpath(b"G0 X1 Y1 Z1\n", format="gcode", units="inch")
    np.testing.assert_allclose(tp.points[0], [25.4, 25.4, 25.4])
    with pytest.raises(ParseError, match="units-conflict"):
        read_toolpath(b"G20\nG0 X1 Y1 Z1\n", format="gcode", units="mm")
    tp = read_toolpath(b"G20\nG0 X1 Y1 Z1\nG1 X2 F10\n", format="gcode")
    np.testing.assert_allclose(tp.points[1], [50.8, 25.4, 25.4])
    assert tp.feed[1] == pytest.approx(254.0)


A = "UNITS/MM\nCUTTER/10,5\nFROM/0,0,10\n"
APT_REJECTS = [
    ("GOTO/1,2,3\n", "apt-units-missing", 1),
    ("UNITS/MM\nGOTO/1,2,3\n", "apt-tool-missing", 2),
    (A + "GOTO/1,2,3,0,1,0\n", "apt-tool-axis", 4),
    (A + "GOTO/1,2,3,0,0,-1\n", "apt-tool-axis", 4),
    (A + "CIRCLE/0,5,0,0,0,1,5\nFEDRAT/100\n", "apt-circle-without-goto", 4),
    (A + "CIRCLE/0,5,0,0,0,1,5\n", "apt-circle-without-goto", 4),
    (A + "GOTO/1,2,$\n", "apt-dangling-continuation", 4),
    (A + "FEDRAT/100,IPR\n", "apt-feed-units", 4),
    (A + "FEDRAT/FAST\n", "apt-feed-units", 4),
    (A + "CUTCOM/LEFT\n", "cutter-compensation", 4),
    (A + "MSYS/10,0,0,1,0,0,0,2,0\n", "transform", 4),  # a Y axis of length 2
    (A + "MSYS/10,0,0,1,0,0,0.1,1,0\n", "transform", 4),  # X and Y not orthogonal
    (A + "MSYS/0,0,0,0,1,0,1,0,0\n", "apt-tool-axis", 4),  # its Z is the part's -Z
    (A + "GOTO/1,2\n", "apt-arguments", 4),
    (A + "GOTO/1,x,3\n", "apt-number", 4),
    (A + "BOGUS/1\n", "apt-unknown-record", 4),
    ("UNITS/FEET\n", "apt-units", 1),
    ("UNITS/MM\nCUTTER/10,6\n", "apt-tool", 2),  # a corner radius above D/2
    ("UNITS/MM\nTLDATA/DRILL,10\n", "apt-tool", 2),
    (A + "CIRCLE/0,0,0,0,0,1,5\nGOTO/0,0,10\n", "arc-radius-mismatch", 4),
]


@pytest.mark.parametrize("program, code, line", APT_REJECTS, ids=[c for _, c, _ in APT_REJECTS])
def test_apt_rejects(program, code, line):
    with pytest.raises(ParseError) as e:
        read_toolpath(program.encode(), format="apt")
    issue = e.value.issues[0]
    assert (issue.code, issue.line) == (code, line), issue


def test_apt_clockwise_circle_about_minus_z():
    tp = read_toolpath((A + "GOTO/5,0,0\nCIRCLE/0,0,0,0,0,-1,5\nGOTO/0,-5,0\n").encode(), format="apt")
    assert_arc(tp, 6, [5, 0, 0], (0, 0), 5, ccw=False, sweep=90)


@pytest.mark.parametrize(
    "text, kw, code",
    [
        ('{"units": "mm", "points": [[0,0,0]]}', {}, "reference-missing"),
        ('{"reference": "tip", "points": [[0,0,0]]}', {}, "units-missing"),
        ('{"units": "m", "reference": "tip", "points": [[0,0,0]]}', {}, "bad-units"),
        ('{"units": "mm", "reference": "tip", "points": [[0,0]]}', {}, "json-point"),
        ('{"units": "mm", "reference": "tip", "points": [[0,0,true]]}', {}, "json-point"),
        ('{"units": "mm", "reference": "tip", "points": [[0,0,0]]', {}, "json-syntax"),
        ('{"units": "mm", "reference": "tip", "points": [[0,0,0]], "extra": 1}', {}, "json-unknown-key"),
        ('{"units": "mm", "reference": "tip", "points": [[0,0,0]]}', {"units": "inch"}, "units-conflict"),
        ('{"units": "mm", "reference": "tip", "points": [[0,0,1e300]]}', {}, "coordinate-range"),
    ],
)
def test_json_rejects(text, kw, code):
    with pytest.raises(ParseError) as e:
        read_toolpath(text.encode(), format="json", **kw)
    assert e.value.issues[0].code == code


def test_json_syntax_error_has_line_and_column():
    with pytest.raises(ParseError) as e:
        read_toolpath(b'{"units": "mm",\n "reference": "tip",\n "points": [[0,0,0],]}', format="json")
    i = e.value.issues[0]
    assert (i.line, i.column) == (3, 21)


@pytest.mark.parametrize(
    "text, kw, code, line",
    [
        ("x,y,z\n0,0,0\n", {"reference": "tip"}, "units-missing", 1),
        ("x,y,z\n0,0,0\n", {"units": "mm"}, "reference-missing", 1),
        ("x,y\n0,0\n", {"units": "mm", "reference": "tip"}, "csv-header", 1),
        ("x,y,z\n0,0,0\n1,2\n", {"units": "mm", "reference": "tip"}, "csv-columns", 3),
        ("x,y,z\n0,0,0\n1,abc,2\n", {"units": "mm", "reference": "tip"}, "bad-number", 3),
        ("x,y,z\n0,0,nan\n", {"units": "mm", "reference": "tip"}, "bad-number", 2),
    ],
)
def test_csv_rejects(text, kw, code, line):
    with pytest.raises(ParseError) as e:
        read_toolpath(text.encode(), format="csv", **kw)
    assert (e.value.issues[0].code, e.value.issues[0].line) == (code, line)


def test_csv_bad_number_column():
    with pytest.raises(ParseError) as e:
        read_toolpath(b"x,y,z\n1.5,abc,2\n", format="csv", units="mm", reference="tip")
    assert e.value.issues[0].column == 5


def test_limits():
    small = Limits(max_bytes=100, max_points=3)
    with pytest.raises(LimitError) as e:
        read_toolpath(b"G21\n" + b"G0 X0 Y0 Z0\n" * 20, limits=small)
    assert e.value.limit == "max_bytes"
    with pytest.raises(LimitError) as e:
        read_toolpath(b"G21\nG0 X0 Y0 Z0\nX1\nX2\nX3\nX4\n", limits=small)
    assert e.value.limit == "max_points"
    with pytest.raises(ParseError, match="coordinate-range"):
        read_toolpath(b"G21\nG0 X0 Y0 Z200000\n")
    with pytest.raises(ParameterError):
        read_toolpath(b"G21\n", format="nc")
    with pytest.raises(ParameterError):
        read_toolpath(b"G21\n", units="furlong")


def test_parse_collects_several_issues():
    with pytest.raises(ParseError) as e:
        read_toolpath((G + "G41 X1\nG1 A1\nG81 X1\n").encode(), format="gcode")
    assert [i.code for i in e.value.issues] == ["compensation-radius", "rotary-axis", "canned-cycle"]


# ---------------------------------------------------------------------------- properties

coords = st.floats(min_value=-500, max_value=500, allow_nan=False).map(lambda v: round(v, 4))


@st.composite
def toolpaths(draw):
    n = draw(st.integers(1, 40))
    pts = np.array([[draw(coords) for _ in range(3)] for _ in range(n)])
    rapid = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    feed = np.full(n, 1000.0)
    return Toolpath(pts, rapid, feed, np.arange(1, n + 1), np.zeros(n, bool), reference="tip", tool_radius=5.0)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(toolpaths())
def test_write_then_read_gives_the_path_back(tp):
    for fmt, text in (("gcode", write_gcode(tp)), ("apt", write_apt(tp))):
        back = read_toolpath(text.encode(), format=fmt)
        np.testing.assert_allclose(back.points, tp.points, atol=1e-9)
        assert (back.rapid | back.breaks).tolist() == (tp.rapid | tp.breaks).tolist()
        assert back.tool_radius in (None, 5.0)
    back = read_toolpath(write_json(tp).encode(), format="json")
    np.testing.assert_allclose(back.points, tp.points, atol=0)
    back = read_toolpath(write_csv(tp).encode(), format="csv", units="mm", reference="tip")
    np.testing.assert_allclose(back.points, tp.points, atol=1e-9)
    assert back.breaks.tolist() == tp.breaks.tolist()


gcode_alphabet = st.sampled_from(
    list('GXYZIJKRNFMSTPOABCDHQLE#%();/ .-+0123456789\n\t=":')
    + [
        "G1 ",
        "G2 ",
        "G3 ",
        "G17",
        "G18",
        "G19",
        "G21\n",
        "G90.1 ",
        "\n",
        "G43 H1 ",
        "G49 ",
        "G28 G91 Z0\n",
        "G53 ",
        "G81 ",
        "G83 ",
        "G73 ",
        "G84 ",
        "G76 ",
        "G98 ",
        "G99 ",
        "G80 ",
        "O1001\n",
        "M6 ",
        "G187 ",
        'MSG("a")',
        "TRANS ",
        "ATRANS ",
        "SUPA ",
        "=AC(",
        "=IC(",
        "CR=",
        "G70 ",
        "G71 ",
        "TRAORI ",
        "MCALL ",
        "CYCLE81(10,0,2,-5)",
        "CYCLE83(5,0,1,-10,,,4,1,,,1,1)",
        "CYCLE8",
        "TURN=",
        "I=AC(",
    ]
)
heidenhain_alphabet = st.sampled_from(
    list("XYZIABCRFMQ+-.0123456789 ;*~\n")
    + [
        "BEGIN PGM T MM\n",
        "L ",
        "CC ",
        "C ",
        "CR ",
        "CP ",
        "LP ",
        "IPA",
        "PR",
        "PA",
        "DR+ ",
        "DR- ",
        "FMAX ",
        "R0 ",
        "M99",
        "M92",
        "CYCL DEF 200 ",
        "CYCL DEF 203 ",
        "CYCL DEF 7.1 ",
        "Q200=",
        "Q201=",
        "Q203=",
        "Q204=",
        "FN 0: Q1=",
        "LBL 1\n",
        "LBL 0\n",
        "CALL LBL 1 REP 2\n",
        "END PGM T MM\n",
        "\n",
    ]
)
apt_alphabet = st.sampled_from(
    list("/,$ .-0123456789\n")
    + ["GOTO/", "UNITS/MM\n", "CUTTER/10\n", "CIRCLE/", "FROM/", "RAPID\n", "FEDRAT/", "$$", "GODLTA/", "\n"]
    + ["CYCLE/DRILL,", "CYCLE/DEEP,", "CYCLE/OFF\n", "CYCLE/ON\n", "FEDTO,", "RAPTO,", "RTRCTO,", "AUTO", "STEP,"]
    + ["MSYS/", "0,1,0,", "1,0,0,", "NURBS/\n", "KNOT/", "CNTRL/", "CUTCOM/OFF\n"]
)


@settings(max_examples=1500, deadline=None)
@given(
    st.one_of(
        st.binary(max_size=300),
        st.lists(gcode_alphabet, max_size=80).map(lambda s: "".join(s).encode()),
        st.lists(apt_alphabet, max_size=60).map(lambda s: "".join(s).encode()),
        st.lists(heidenhain_alphabet, max_size=60).map(lambda s: "".join(s).encode()),
    ),
    st.sampled_from([None, "gcode", "heidenhain", "apt", "json", "csv"]),
    st.sampled_from([None, "mm"]),
    st.sampled_from([None, "fanuc", "linuxcnc", "sinumerik", "haas"]),
)
def test_any_bytes_parse_or_raise_our_parse_error(data, fmt, units, dialect):
    try:
        tp = read_toolpath(
            data, format=fmt, units=units, reference="tip", tool_radius=5.0 if fmt == "apt" else None, dialect=dialect
        )
    except ParseError as e:
        assert e.issues and all(i.line >= 1 and i.column >= 1 for i in e.issues)
    else:
        assert np.isfinite(tp.points).all() and len(tp) > 0


def _binary_stl() -> bytes:
    tri = b"\x00" * 48 + b"\x00\x00"
    return b"binary stl".ljust(80, b" ") + (2).to_bytes(4, "little") + tri * 2


@pytest.mark.parametrize(
    "data, kind",
    [
        (b"\x89PNG\r\n\x1a\n" + b"\x00" * 40, "a PNG image"),
        (b"\xff\xd8\xff\xe0" + b"\x00" * 40, "a JPEG image"),
        (b"%PDF-1.7\n%\xe2\xe3\n1 0 obj\n", "a PDF document"),
        (b"PK\x03\x04" + b"\x00" * 40, "a zip archive"),
        (b"\x1f\x8b\x08\x00" + b"\x00" * 20, "a gzip archive"),
        (b"ISO-10303-21;\nHEADER;\nFILE_DESCRIPTION(('part'),'2;1');\n", "a STEP model"),
        (b"solid part\n facet normal 0 0 1\n  outer loop\n", "an ASCII STL mesh"),
        (_binary_stl(), "a binary STL mesh"),
        (b"# obj\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "an OBJ mesh"),
        (b"0\nSECTION\n2\nHEADER\n", "a DXF drawing"),
    ],
)
def test_a_file_that_is_no_toolpath_is_named_for_what_it_is(data, kind):
    """An image, a document, an archive, a mesh or a CAD model sent as a toolpath: named, with the
    formats accepted — not a NUL byte at a column of line 1."""
    with pytest.raises(ParseError) as e:
        read_toolpath(data)
    issue = e.value.issues[0]
    assert issue.code == "not-a-toolpath" and kind in issue.message and "G-code" in issue.message
