"""What a few bytes may expand into: pecks of a nanometre, a hundred million turns, an arc of
ten metres at a nanometre, a peck depth that grows, are refused at their block (line, column,
what they would have made) before a point is made; a file may make at most points_per_byte
points per byte (and never fewer than MIN_POINTS); tolerances that divide have a floor; and
no input of a kilobyte, of any reader and any construct, allocates more than 100 MB or runs
more than 2 s."""

import gc
import math
import time
import tracemalloc

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.errors import LimitError, ParameterError, ParseError
from service.toolpath.formats.arcs import MIN_CHORD_TOLERANCE
from service.toolpath.formats.detect import read_toolpath
from service.toolpath.model import MIN_POINTS, Limits

HEIDENHAIN_DRILL = (
    "0 BEGIN PGM T MM\n1 TOOL CALL 1 Z S1000\n2 L X0 Y0 Z10 FMAX\n"
    "3 CYCL DEF 200 DRILLING Q200=+2 Q201=-50 Q206=+150 Q202={q202} Q210=+0 Q203=+0 Q204=+50 Q211=+0{extra}\n"
    "4 L X10 Y10 FMAX M99\n5 END PGM T MM\n"
)
HOSTILE = {
    # name: (file, reader options, the line that would expand)
    "G83 pecks of 10 nm": (
        "%\nO1\nG21 G90 G17\nG0 X0 Y0 Z10\nG98 G83 X10 Y10 Z-50 R2 Q0.00000001 F100\nG80\nM30\n%\n",
        {},
        5,
    ),
    "Heidenhain Q202 of 10 nm": (HEIDENHAIN_DRILL.format(q202="+0.00000001", extra=""), {}, 5),  # its call, M99
    "Sinumerik TURN=100000000": (
        "N10 G71 G90 G17\nN20 G0 X0 Y0 Z0\nN30 G2 X0 Y0 I10 J0 TURN=100000000 F100\nN40 M30\n",
        {"dialect": "sinumerik"},
        3,
    ),
    "APT CYCLE/DEEP STEP of 10 nm": (
        "UNITS/MM\nCUTTER/10\nFROM/0,0,10\nCYCLE/DRILL,DEEP,STEP,0.00000001,RAPTO,3.0,FEDTO,-50.0,MMPM,250\n"
        "GOTO/10,10,0\nCYCLE/OFF\nFINI\n",
        {"tool_radius": 5.0},
        5,
    ),
    "APT CYCLE/DEEP STEP subnormal (5e-324)": (  # the peck count is infinite: found by the fuzz below
        "UNITS/MM\nCUTTER/10\nFROM/0,0,10\nCYCLE/DRILL,DEEP,STEP,5e-324,RAPTO,3.0,FEDTO,-50.0,MMPM,250\n"
        "GOTO/10,10,0\nCYCLE/OFF\nFINI\n",
        {"tool_radius": 5.0},
        5,
    ),
    "G83 pecks subnormal (5e-324)": (
        "%\nO1\nG21 G90 G17\nG0 X0 Y0 Z10\nG98 G83 X10 Y10 Z-50 R2 Q5e-324 F100\nG80\nM30\n%\n",
        {},
        5,
    ),
    "an arc of R 10 m at 1 nm": (
        "G21 G90 G17\nG0 X0 Y0 Z0\nG2 X0 Y0 I10000 J0 F100\nM30\n",
        {"chord_tolerance": 1e-6},
        3,
    ),
    "Sinumerik CYCLE83 pecks of 10 nm": (
        "N10 G71 G90 G17\nN20 G0 X0 Y0 Z10\nN30 CYCLE83(10, 0, 2, -50, , 1.99999999, , 0, 0, 0, 1, 0)\n",
        {"dialect": "sinumerik"},
        3,
    ),
}


def _read(data: bytes, **options):
    """The toolpath; `_read.last`: the CPU time it took (not the wall's: the machine is shared)
    and the most memory allocated at once while reading, both of one read under tracemalloc
    (whose bookkeeping only adds time: a read it times under 2 s takes less without it)."""
    gc.collect()  # the garbage of what was read before is not this read's time
    tracemalloc.start()
    t0 = time.process_time()
    try:
        return read_toolpath(data, units="mm", **options)
    finally:
        took = time.process_time() - t0
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        if took >= 2.0:  # timed again without the tracer's own cost
            t0 = time.process_time()
            try:
                read_toolpath(data, units="mm", **options)
            except (LimitError, ParseError):
                pass
            took = time.process_time() - t0
        _read.last = (took, peak)


@pytest.mark.parametrize("name", list(HOSTILE))
def test_an_expansion_over_the_limit_is_refused_at_its_block_before_it_allocates(name):
    text, options, line = HOSTILE[name]
    with pytest.raises((LimitError, ParseError)) as err:
        _read(text.encode(), **options)
    took, peak = _read.last
    assert peak < 20e6 and took < 1.0, (took, peak)  # nothing was made of it
    exc = err.value
    if isinstance(exc, ParseError):  # a cycle's own refusal (a degression to nothing is a parameter it checks)
        assert exc.issues[0].line == line, exc.issues
        return
    assert exc.line == line and exc.column >= 1
    assert exc.limit == "points_per_byte" and "would make" in str(exc) and f"line {line}" in str(exc)


def test_a_long_helix_of_a_short_file_is_within_what_any_file_may_make():
    """A thread milled in 100 turns of 10 mm at 1 µm: 100 × 1,111 chords from 60 bytes."""
    text = "G21 G90 G17\nG0 X10 Y0 Z0\nG2 X10 Y0 Z-100 I-10 J0 TURN=99 F100\nM30\n"
    tp = _read(text.encode(), dialect="sinumerik")
    chords = math.ceil(100 * 2 * math.pi / (2 * math.acos(1 - 0.001 / 10)) - 1e-12)
    assert len(tp) == 1 + chords and chords > 20_000 and len(tp) <= MIN_POINTS
    assert tp.points[-1] == pytest.approx([10.0, 0.0, -100.0])


def test_a_file_may_make_points_per_byte_points_and_max_points_in_all():
    limits = Limits()
    assert limits.points_for(10) == MIN_POINTS
    assert limits.points_for(10_000) == limits.points_per_byte * 10_000
    assert limits.points_for(10**9) == limits.max_points
    # one hole of 101 pecks (3 moves each) fits 400 points; a file allowed 300 does not take it
    text = b"G21 G90 G17\nG0 X0 Y0 Z10\nG98 G83 X1 Y1 Z-100 R0 Q1 F100\nG80\n"
    assert len(read_toolpath(text, units="mm", limits=Limits(max_points=400, points_per_byte=10))) < 400
    with pytest.raises(LimitError) as err:
        read_toolpath(text, units="mm", limits=Limits(max_points=300, points_per_byte=10))
    assert err.value.limit == "max_points" and err.value.line == 3


@pytest.mark.parametrize("tol", [1e-300, 1e-9, 0.0, -1.0, 2.0])
def test_the_chord_tolerance_has_a_floor(tol):
    with pytest.raises(ParameterError, match="chord_tolerance"):
        read_toolpath(b"G21 G90\nG0 X0 Y0 Z0\nG2 X0 Y0 I10 J0\n", units="mm", chord_tolerance=tol)
    assert len(read_toolpath(b"G21 G90\nG0 X0 Y0 Z0\nG2 X0 Y0 I1 J0\n", chord_tolerance=MIN_CHORD_TOLERANCE)) > 1000


@pytest.mark.parametrize(
    "q202, extra, what",
    [("-5", "", "Q202 must be > 0"), ("+5", " Q213=+0.5", "Q213"), ("+5", " Q212=-1", "Q212")],
)
def test_heidenhain_drilling_parameters_that_would_never_end_are_refused(q202, extra, what):
    text = HEIDENHAIN_DRILL.format(q202=q202, extra=extra).replace("CYCL DEF 200", "CYCL DEF 203")
    with pytest.raises(ParseError) as err:
        read_toolpath(text.encode())
    assert err.value.issues[0].line == 4 and what in err.value.issues[0].message


# every construct that expands, with numbers from the sane to the absurd
NUM = st.one_of(
    st.sampled_from([0, 1e-12, 1e-9, 1e-6, 0.001, 0.1, 1, 7.5, 100, 1e4, 1e6, 1e9, 1e12]),
    st.floats(-1e6, 1e6, allow_nan=False),
).map(lambda v: f"{v:.12g}")
GCODE = st.one_of(
    st.builds("G83 X{} Y{} Z{} R{} Q{} F100".format, NUM, NUM, NUM, NUM, NUM),
    st.builds("G73 X{} Y{} Z{} R{} Q{} L{} F100".format, NUM, NUM, NUM, NUM, NUM, st.integers(0, 20000)),
    st.builds("G2 X{} Y{} I{} J{} F100".format, NUM, NUM, NUM, NUM),
    st.builds("G3 X{} Y{} Z{} R{} F100".format, NUM, NUM, NUM, NUM),
    st.builds("G2 X{} Y{} I{} J{} TURN={}".format, NUM, NUM, NUM, NUM, NUM),
    st.builds("CIP X{} Y{} I1={} J1={}".format, NUM, NUM, NUM, NUM),
    st.builds("CYCLE83({}, 0, 2, {}, , {}, , {}, 0, 0, 1, 0)".format, NUM, NUM, NUM, NUM),
    st.sampled_from(["G0 X0 Y0 Z10", "G1 X5 Y5 Z-1 F100", "G80", "G91", "G90", "G17", "G18"]),
)
HEIDENHAIN = st.one_of(
    st.builds(
        lambda q, dec, m, z: (
            HEIDENHAIN_DRILL.format(q202=q, extra=f" Q212=+{dec} Q205=+{m}")
            .replace("CYCL DEF 200", "CYCL DEF 203")
            .replace("Q201=-50", f"Q201=-{z}")
        ),
        NUM,
        NUM,
        NUM,
        NUM,
    ),  # fmt: skip
    st.builds(
        "0 BEGIN PGM T MM\n1 L X0 Y0 Z0 FMAX\n2 CC X{} Y{}\n3 CP IPA{} IZ{} DR+\n4 END PGM T MM\n".format,
        NUM,
        NUM,
        NUM,
        NUM,
    ),  # fmt: skip
)
APT = st.builds(
    "UNITS/MM\nCUTTER/10\nFROM/0,0,10\nCYCLE/DRILL,DEEP,STEP,{},RAPTO,{},FEDTO,{},MMPM,250\nGOTO/{},{},0\n"
    "CIRCLE/0,0,0,0,0,1,{}\nGOTO/{},0,0\nFINI\n".format, NUM, NUM, NUM, NUM, NUM, NUM, NUM,
)  # fmt: skip
PROGRAMS = st.one_of(
    st.lists(GCODE, min_size=1, max_size=20).map(lambda b: ("gcode", "G21 G90 G17\nG0 X0 Y0 Z10\n" + "\n".join(b))),
    st.lists(GCODE, min_size=1, max_size=20).map(lambda b: ("sinumerik", "G71 G90 G17\nG0 X0 Y0 Z10\n" + "\n".join(b))),
    HEIDENHAIN.map(lambda t: ("heidenhain", t)),
    APT.map(lambda t: ("apt", t)),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(PROGRAMS, st.sampled_from([0.001, MIN_CHORD_TOLERANCE, 0.1]))
def test_no_kilobyte_of_any_reader_allocates_100_mb_or_runs_2_s(program, tol):
    kind, text = program
    data = text.encode()[:1024]
    options = {"dialect": "sinumerik"} if kind == "sinumerik" else {}
    if kind == "apt":
        options["tool_radius"] = 5.0
    try:
        tp = _read(data, chord_tolerance=tol, **options)
        assert len(tp) <= Limits().points_for(len(data))
    except (LimitError, ParseError):
        pass
    took, peak = _read.last
    assert peak < 100e6 and took < 2.0, (kind, took, peak, text[:200])
    _read.worst = max(getattr(_read, "worst", (0.0, 0.0, "")), (took, peak, kind))
