"""The cutters: the tool model's validation, and the Z-buffer of every shape against its slow
twin (golden section on the whole profile) to 1e-9 mm, against a dense sampling of the tool,
against the ball kernel for a ball, and against the closed-form scallops of a flat end on an
inclined plane and of a bull-nose on a flat floor."""

import math

import numpy as np
import pytest

from service.errors import ParameterError
from service.geometry.kernels.capsule import capsule_low
from service.geometry.kernels.cusps import cusps, cusps_reference, envelope_between
from service.geometry.kernels.cutters import profile_at, tool_low, tool_low_reference, tool_low_sampled
from service.geometry.kernels.zbuffer import zbuffer, zbuffer_tools
from service.toolpath.cutters import Tool, ball, tool_from_apt, tool_from_json
from tests.helpers.toolpaths import three_tool_gcode

TOOLS = {
    "ball": ball(5.0),
    "flat": Tool("flat", 10.0),
    "bull": Tool("bull", 10.0, corner_radius=2.0),
    "bull-thin": Tool("bull", 12.0, corner_radius=0.5),
    "tapered": tool_from_json({"shape": "tapered", "tip_radius": 1.0, "taper_angle": 5.0, "flute_length": 30.0}),
    "drill": Tool("drill", 6.8, point_angle=118.0),
}


def segments(rng, n):
    """Tip segments of every kind: level passes, ramps, plunges, steep climbs, points."""
    A = rng.uniform(-6, 6, (n, 3))
    kind = rng.integers(0, 5, n)
    d = rng.normal(0, 4, (n, 3))
    d[kind == 0, 2] = 0.0  # level
    d[kind == 1, :2] = 0.0  # vertical plunge
    d[kind == 2, 2] *= 0.05  # a gentle ramp
    d[kind == 3, 2] *= 4  # steep
    d[kind == 4] = 0.0  # the tool at rest
    return A, A + d


@pytest.mark.parametrize("name", list(TOOLS))
def test_every_shape_against_its_slow_twin(name):
    tool = TOOLS[name]
    row = tool.row()
    rng = np.random.default_rng(sum(map(ord, name)))
    A, B = segments(rng, 300)
    q = (A[:, :2] + B[:, :2]) / 2 + rng.uniform(-1.2, 1.2, (300, 2)) * tool.rho_max
    met = 0
    for k in range(len(A)):
        fast = tool_low(q[k, 0], q[k, 1], *A[k], *B[k], row)
        slow = tool_low_reference(q[k, 0], q[k, 1], A[k], B[k], tool)
        assert math.isinf(fast) == math.isinf(slow), (k, fast, slow)
        if math.isfinite(fast):
            met += 1
            assert fast == pytest.approx(slow, abs=1e-9), (k, A[k], B[k], q[k])
    assert met > 150


@pytest.mark.parametrize("name", list(TOOLS))
def test_every_shape_against_a_dense_sampling_of_the_tool(name):
    """The twin and the kernels model the same solid: a brute force over 4001 positions of
    the tool along the segment is never below them and within the sampling's reach above."""
    tool = TOOLS[name]
    rng = np.random.default_rng(7)
    A, B = segments(rng, 60)
    for k in range(len(A)):
        x, y = rng.uniform(-7, 7, 2)
        fast = tool_low(x, y, *A[k], *B[k], tool.row())
        brute = tool_low_sampled(x, y, A[k], B[k], tool)
        if math.isfinite(brute):
            assert brute >= fast - 1e-9
            # a step of |AB|/4000 along a profile whose slope is at most that of the segment
            # plus the tool's steepest (capped: near the rim of a ball h' is unbounded)
            assert brute - fast <= 2e-2, (k, brute, fast)


def test_the_ball_shape_is_the_capsule():
    rng = np.random.default_rng(3)
    A, B = segments(rng, 200)
    row = ball(5.0).row()
    for k in range(len(A)):
        x, y = rng.uniform(-9, 9, 2)
        got = tool_low(x, y, *A[k], *B[k], row)
        want = capsule_low(x, y, A[k, 0], A[k, 1], A[k, 2] + 5, B[k, 0], B[k, 1], B[k, 2] + 5, 5.0)
        assert got == want or (math.isinf(got) and math.isinf(want))


def zigzag_tips(y0, y1, s, z_of_y, x0=-10.0, x1=30.0):
    a, b = [], []
    for y in np.arange(y0, y1 + 1e-9, s):
        a.append([x0, y, z_of_y(y)])
        b.append([x1, y, z_of_y(y)])
    return np.array(a), np.array(b)


def zbuffer_of(tool, a, b, xs, ys, g):
    """The feed heights of one tool over the grid xs × ys (step g)."""
    n = len(a)
    rows = tool.row()[None]
    return zbuffer_tools(a, b, np.zeros(n, bool), np.zeros(n, np.int64), rows, xs[0], ys[0], g, len(xs), len(ys))[0]


def test_bull_nose_scallop_on_a_flat_floor_is_the_closed_form():
    """Level passes s apart on z = 0: between two passes the floor keeps the corner's cusp,
    r − √(r² − (s/2 − r0)²) with r0 = R − r (nothing where s/2 ≤ r0)."""
    tool = Tool("bull", 10.0, corner_radius=2.0)
    for s in (7.0, 8.0, 9.5):
        a, b = zigzag_tips(0, 40, s, lambda y: 0.0)
        g = 0.01
        xs, ys = np.arange(0, 20, 1.0), np.arange(10, 10 + s + 1e-9, g)
        zf = zbuffer_of(tool, a, b, xs, ys, g)
        r0, r = 3.0, 2.0
        want = r - math.sqrt(r * r - (s / 2 - r0) ** 2) if s / 2 > r0 else 0.0
        assert zf.max() == pytest.approx(want, abs=1e-5)  # the grid holds the midpoint to 5e-3 mm
        assert zf.min() == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("name", ["ball", "flat", "bull", "tapered"])
def test_the_cusp_between_two_passes_against_its_slow_twin(name):
    """Where two passes' swept envelopes cross (technique a's step-over for a bull-nose) equals
    the twin's crossing to 1e-9 mm, on rising, curving passes with a gap in one (NaN), on
    planes through and off the sampled x, between contacts close together and far apart; and
    the envelope between them is the lower of the two passes' `tool_low`."""
    tool = TOOLS[name]
    xs = np.linspace(0.0, 3.0, 5)
    za = 0.3 * xs + 0.05 * xs**2
    zb = za + 0.1 * np.sin(3 * xs) + 0.02
    zb[3] = np.nan
    X = np.array([0.4, 1.5, 2.2, 2.9, 0.0])
    lo = np.array([0.0, -0.3, 0.2, 0.1, 0.5])
    hi = np.array([1.7, 1.2, 1.9, 0.9, 0.5])
    ours = cusps(xs, 0.0, za, 1.7, zb, tool.row(), X, lo, hi)
    twin = cusps_reference(xs, 0.0, za, 1.7, zb, tool, X, lo, hi)
    assert np.array_equal(np.isnan(ours[:, 1]), np.isnan(twin[:, 1]))
    assert np.isfinite(ours[:, 1]).sum() >= 4
    assert np.nanmax(np.abs(ours[:, 1] - twin[:, 1])) < 1e-9
    Y = lo[:, None] + (hi - lo)[:, None] * np.array([0.25, 0.5, 0.75])
    env = envelope_between(xs, 0.0, za, 1.7, zb, tool.row(), X, Y)
    for k, m in [(0, 1), (2, 0), (3, 2)]:
        want = min(
            tool_low_reference(X[k], Y[k, m], (xs[i], y, z[i]), (xs[i + 1], y, z[i + 1]), tool)
            for y, z in ((0.0, za), (1.7, zb))
            for i in range(len(xs) - 1)
            if np.isfinite(z[i]) and np.isfinite(z[i + 1])
        )
        assert env[k, m] == pytest.approx(want, abs=1e-9)


def test_the_cusp_of_a_bull_nose_on_a_flat_floor_is_the_closed_form():
    """Two level passes s apart on z = 0, contacts under the corners that face each other: the
    envelopes cross midway at r − √(r² − (s/2 − r0)²)."""
    tool = Tool("bull", 10.0, corner_radius=2.0)
    xs = np.linspace(0.0, 20.0, 41)
    for s in (7.0, 8.0, 9.5):
        r0, r = 3.0, 2.0
        X, lo, hi = np.array([10.0]), np.array([r0]), np.array([s - r0])
        top = cusps(xs, 0.0, np.zeros(41), s, np.zeros(41), tool.row(), X, lo, hi)
        assert top[0, 0] == pytest.approx(s / 2, abs=1e-9)
        assert top[0, 1] == pytest.approx(r - math.sqrt(r * r - (s / 2 - r0) ** 2), abs=1e-12)


def test_flat_end_scallop_on_an_inclined_plane_is_the_closed_form():
    """A flat end climbing a plane of slope m across passes s apart sits on its uphill rim:
    it leaves a staircase whose steps stand m·s above the plane at most."""
    tool = Tool("flat", 10.0)
    m = 0.2
    for s in (1.0, 2.5):
        a, b = zigzag_tips(-20, 60, s, lambda y: m * (y + 5.0))  # the rim at y + R on the plane
        g = 0.005
        xs, ys = np.arange(0, 20, 1.0), np.arange(10, 10 + 2 * s, g)
        zf = zbuffer_of(tool, a, b, xs, ys, g)
        excess = zf - m * ys[:, None]
        assert excess.min() >= -1e-12
        assert excess.max() == pytest.approx(m * s, abs=m * g + 1e-9)


def test_the_kernels_profile_is_the_models():
    for tool in TOOLS.values():
        row = tool.row()
        for rho in np.linspace(0.0, tool.rho_max, 301):
            assert profile_at(rho, row) == pytest.approx(tool.height(rho), abs=1e-12), (tool.shape, rho)


def test_zbuffer_with_tool_changes_against_the_twin_point_by_point():
    """Every shape on one path (flat, bull, ball, tapered, drill), rapids among them: every grid
    point's height is the lowest twin answer over the segments of its kind (the kernel skips a
    segment over a row where it cannot go below what is there: the answer is the same)."""
    rng = np.random.default_rng(9)
    tools = [TOOLS["flat"], TOOLS["bull"], TOOLS["ball"], TOOLS["tapered"], TOOLS["drill"]]
    A, B = segments(rng, 45)
    tool_of = np.repeat(np.arange(5), 9)
    rapid = rng.random(45) < 0.2
    rows = np.array([t.row() for t in tools])
    g = 0.9
    xs, ys = np.arange(-8, 8, g), np.arange(-8, 8, g)
    zf, zr, sf, sr, _ = zbuffer_tools(A, B, rapid, tool_of, rows, xs[0], ys[0], g, len(xs), len(ys))
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            for kind, z, s in ((False, zf, sf), (True, zr, sr)):
                ks = np.nonzero(rapid == kind)[0]
                want = min(tool_low_reference(x, y, A[k], B[k], tools[tool_of[k]]) for k in ks)
                assert z[j, i] == pytest.approx(want, abs=1e-9) or (math.isinf(want) and math.isinf(z[j, i]))
                if math.isfinite(want):
                    k = s[j, i]
                    assert tool_low_reference(x, y, A[k], B[k], tools[tool_of[k]]) == pytest.approx(want, abs=1e-9)


def test_the_ball_tool_kernel_equals_the_ball_zbuffer():
    rng = np.random.default_rng(4)
    A, B = segments(rng, 80)
    rapid = rng.random(80) < 0.3
    g = 0.37
    xs, ys = np.arange(-9, 9, g), np.arange(-9, 9, g)
    want = zbuffer(A + [0, 0, 5], B + [0, 0, 5], rapid, 5.0, xs[0], ys[0], g, len(xs), len(ys))
    got = zbuffer_tools(A, B, rapid, np.zeros(80, np.int64), ball(5.0).row()[None], xs[0], ys[0], g, len(xs), len(ys))
    for w, h in zip(want[:4], got[:4], strict=True):
        assert np.array_equal(w, h)


@pytest.mark.parametrize(
    "doc, field",
    [
        ({"shape": "bull", "diameter": 10, "corner_radius": 6}, "tool.corner_radius"),
        ({"shape": "bull", "diameter": 10}, "tool.corner_radius"),
        ({"shape": "flat", "diameter": -1}, "tool.diameter"),
        ({"shape": "flat", "diameter": 10, "corner_radius": 1}, "tool.corner_radius"),
        ({"shape": "ball", "diameter": 10, "corner_radius": 4}, "tool.corner_radius"),
        ({"shape": "reamer", "diameter": 10}, "tool.shape"),
        ({"shape": "drill", "diameter": 10}, "tool.point_angle"),
        ({"shape": "tapered", "tip_radius": 1, "taper_angle": 50, "flute_length": 20}, "tool.taper_angle"),
        ({"shape": "tapered", "tip_radius": 1, "taper_angle": 5}, "tool.flute_length"),
        ({"shape": "flat", "diameter": 10, "colour": "red"}, "tool"),
        ({"shape": "flat", "diameter": "10"}, "tool.diameter"),
        ({"shape": "flat", "diameter": 10, "holder": [{"diameter": 30, "length": -2}]}, "tool.holder[0]"),
    ],
)
def test_bad_tools_name_their_field(doc, field):
    with pytest.raises(ParameterError) as exc:
        tool_from_json(doc)
    assert exc.value.param == field


def test_apt_cutters():
    assert tool_from_apt([10.0, 5.0]).shape == "ball"
    assert tool_from_apt([10.0, 0.0]).shape == "flat"
    bull = tool_from_apt([10.0, 2.0, 3.0, 2.0, 0.0, 0.0, 40.0])
    assert (bull.shape, bull.corner_radius, bull.flute_length) == ("bull", 2.0, 40.0)
    taper = tool_from_apt([0.0 + 6.0, 1.0, 0.0, 1.0, 5.0, 0.0, 30.0])
    assert taper.shape == "tapered" and taper.tip_radius == 1.0
    with pytest.raises(ParameterError):
        tool_from_apt([10.0, 2.0, 1.0, 2.0])  # a corner off (d/2 − r, r)
    with pytest.raises(ParameterError):
        tool_from_apt([10.0, 6.0])
    drill = tool_from_apt([6.5, 0.0, 3.25, 1.952797, 31.0, 0.0, 105.0])  # SolidWorks CAM's jobber drill
    assert drill.shape == "drill" and drill.point_angle == pytest.approx(118.0)
    with pytest.raises(ParameterError):
        tool_from_apt([6.0, 1.0, 0.0, 1.0, 5.0])  # a taper without its flute length


def _apt_zone(lines, cutter, x0, x1, y0, y1, s, z=0.0):
    lines.append(cutter)
    lines.append("RAPID")
    lines.append(f"GOTO/{x0:.4f},{y0:.4f},10.0000")
    for k, y in enumerate(np.arange(y0, y1 + 1e-9, s)):
        xa, xb = (x0, x1) if k % 2 == 0 else (x1, x0)
        lines.append(f"GOTO/{xa:.4f},{y:.4f},{z:.4f}")
        lines.append(f"GOTO/{xb:.4f},{y:.4f},{z:.4f}")
    lines.append("RAPID")
    lines.append(f"GOTO/{xb:.4f},{y:.4f},10.0000")


def three_tool_apt() -> bytes:
    """Flat, bull-nose and ball passes side by side on the block top, one CUTTER each."""
    lines = ["PARTNO/THREE TOOLS", "UNITS/MM", "FEDRAT/1000"]
    _apt_zone(lines, "CUTTER/10.0,0.0", 2, 14, 30, 62, 4.0)
    _apt_zone(lines, "CUTTER/10.0,2.0", 20, 28, 30, 62, 8.0)
    _apt_zone(lines, "CUTTER/10.0,5.0", 36, 44, 30, 62, 1.0)
    lines.append("FINI")
    return ("\n".join(lines) + "\n").encode()


def test_three_tools_check_end_to_end(part):
    """The APT program's three cutters, each segment with its own: the flat end leaves the
    floor exact, the bull-nose its corner's cusp, the ball its scallop; the report names the
    tools and the tool of each worst point; each tool's excess is judged for reach by its own shape."""
    from service.check.params import CheckParams
    from service.check.report import summarize
    from service.check.run import run_check
    from service.check.statuses import EXCESS, IN_BAND
    from service.toolpath.formats import read_toolpath

    path = read_toolpath(three_tool_apt())
    assert [t.shape for t in path.tools] == ["flat", "bull", "ball"]
    res = run_check(path, CheckParams(5.0, grid_step=0.1, window=(2, 40, 48, 50)), part)
    x = res.xs[res.ij[:, 1]]
    zones = {"flat": (3, 13), "bull": (21, 27), "ball": (37, 43)}
    for index, (name, (x0, x1)) in enumerate(zones.items()):
        m = (x >= x0) & (x <= x1)
        assert (res.tool[m] == index).all(), name
        if name == "flat":
            assert np.abs(res.e[m]).max() < 1e-12
        if name == "bull":
            want = 2.0 - math.sqrt(4.0 - (4.0 - 3.0) ** 2)
            assert res.e[m].max() == pytest.approx(want, abs=1e-9)  # y = 34, 42, 50 are grid lines
            assert (res.status[m & (res.e > 0.02)] == EXCESS).all()
        if name == "ball":
            assert res.e[m].max() == pytest.approx(5 - math.sqrt(25 - 0.25), abs=1e-4)
            assert (res.status[m] == EXCESS).sum() + (res.status[m] == IN_BAND).sum() == m.sum()
    rep = summarize(res)
    assert [t["shape"] for t in rep["tools"]] == ["flat", "bull", "ball"]
    assert [t["reachability"] for t in rep["tools"]] == [True, True, True]
    # each worst point names the cutter of the segment that made it (the worst: x = 31.1,
    # where neither the bull-nose's passes nor their links reach and the ball's rim does)
    where = {(round(float(x[k]), 6), round(float(res.ys[res.ij[k, 0]]), 6)): k for k in range(len(x))}
    for wp in rep["worst_points"]:
        k = where[(round(wp["x"], 6), round(wp["y"], 6))]
        assert wp["tool"] == res.tool[k] and wp["toolpath_line"] == res.line[k]
    assert {wp["tool"] for wp in rep["worst_points"]} <= {0, 1, 2}


def test_gcode_tool_changes_resolve_through_the_posts_comments_or_a_table(part):
    """T… M6 with Fusion's tool comments: the same deviations as the APT program's CUTTERs;
    with a table instead, the table's tools; a T number nothing defines: 422 with its line."""
    from service.check.admission import prepare
    from service.check.params import CheckRequest
    from service.check.run import run_check
    from service.errors import ParseError
    from service.toolpath.formats import read_toolpath

    req = CheckRequest(grid_step=0.1, region="2,40,48,50")
    path, params = prepare(three_tool_gcode(), req)
    assert [t.shape for t in path.tools] == ["flat", "bull", "ball"] and params.tool_radius == 5.0
    got = run_check(path, params, part)
    apt = read_toolpath(three_tool_apt())
    want = run_check(apt, params, part)
    assert np.array_equal(got.status, want.status) and np.allclose(got.e, want.e, atol=1e-12, equal_nan=True)
    table = '{"1": "flat,10", "2": {"shape": "bull", "diameter": 10, "corner_radius": 2}, "3": "ball,10"}'
    path2, _ = prepare(three_tool_gcode(comments=False), CheckRequest(grid_step=0.1, tools=table))
    assert [t.describe() for t in path2.tools] == [t.describe() for t in path.tools]

    # where each came from, as the report tells it: the T number and the line of its first call
    def calls(program: bytes) -> list[int]:
        return [
            k + 1 for k, ln in enumerate(program.decode().splitlines()) if ln.startswith(("T1 M6", "T2 M6", "T3 M6"))
        ]

    said = "T{}: the post's tool comment (first called on line {})"
    assert path.tool_sources == [said.format(n, ln) for n, ln in zip((1, 2, 3), calls(three_tool_gcode()), strict=True)]
    said = "T{}: the request's tools table (first called on line {})"
    assert path2.tool_sources == [
        said.format(n, ln) for n, ln in zip((1, 2, 3), calls(three_tool_gcode(comments=False)), strict=True)
    ]
    assert (
        apt.tool_sources is None
        and prepare(three_tool_apt(), req)[0].tool_sources == ["the file's CUTTER/TLDATA record"] * 3
    )
    with pytest.raises(ParseError) as exc:
        prepare(three_tool_gcode(comments=False), CheckRequest(grid_step=0.1, tools='{"1": "flat,10", "2": "ball,10"}'))
    issue = exc.value.issues[0]
    assert issue.code == "tool-undefined" and "T3" in issue.message
    assert three_tool_gcode(comments=False).decode().splitlines()[issue.line - 1].startswith("T3 M6")
    with pytest.raises(ParseError) as exc:  # no comments, no table
        prepare(three_tool_gcode(comments=False), CheckRequest(grid_step=0.1))
    assert [i.code for i in exc.value.issues] == ["tool-undefined"] * 3


def test_a_drill_in_the_posts_list_is_its_point_and_a_tap_is_refused_with_its_line():
    from service.check.admission import prepare
    from service.check.params import CheckRequest
    from service.errors import ParseError

    text = three_tool_gcode().decode().replace("(T2 D=10. CR=2. - ZMIN=0. - BULL NOSE END MILL)",
                                               "(T2 D=6.8 CR=0. TAPER=118DEG - ZMIN=-20. - DRILL)")  # fmt: skip
    path, _ = prepare(text.encode(), CheckRequest(grid_step=0.1))
    assert path.tools[1].describe() == "drill D6.8 118°"
    tapped = text.replace(
        "(T2 D=6.8 CR=0. TAPER=118DEG - ZMIN=-20. - DRILL)", "(T2 D=8. CR=0. - ZMIN=-15. - RIGHT HAND TAP)"
    )
    with pytest.raises(ParseError) as exc:
        prepare(tapped.encode(), CheckRequest(grid_step=0.1))
    issue = exc.value.issues[0]
    assert issue.code == "tool-unsupported" and "tap" in issue.message
    assert tapped.splitlines()[issue.line - 1].startswith("T2 M6")


def test_tool_specs():
    from service.toolpath.cutters import parse_tool, tools_from_comments

    assert parse_tool("bull,10,2") == Tool("bull", 10.0, corner_radius=2.0)
    assert parse_tool("ball,6").corner_radius == 3.0
    assert parse_tool('{"shape": "flat", "diameter": 8}').shape == "flat"
    for bad in ("bull,10", "cone,10", "flat,ten", "{", '{"shape": "flat"'):
        with pytest.raises(ParameterError):
            parse_tool(bad)
    inch = tools_from_comments("(T7 D=0.75 CR=0. - ZMIN=-3.005 - FLAT END MILL)\n", 25.4)
    assert inch[7].shape == "flat" and inch[7].diameter == pytest.approx(19.05)
    mc = tools_from_comments("( T1 | FLAT END MILL - 6 | H1 | D1 | CONTROL COMP | TOOL DIA. - 6. )", 1.0)
    assert mc[1].shape == "flat" and mc[1].diameter == 6.0


HYPERMILL = (
    "0 BEGIN PGM FINISH MM\n"
    "1 ; --- TOOLLIST BEGIN ---\n"
    "2 ; T4711 | BALL-D10 / DM=10 CR=5 TL=90\n"
    "3 ; T815 | TORUS-D10-R2 / DM=10 CR=2 TL=80\n"
    "4 ; --- TOOLLIST END ---\n"
    "5 * - T4711 | BALL-D10 / DM=10 CR=5 TL=90\n"
    '6 TOOL CALL "HM-0010" Z S9000\n'
    "7 L X+5 Y+40 Z+10 R0 FMAX\n8 L Z+0 F1000\n9 L X+15\n"
    "10 * - T815 | TORUS-D10-R2 / DM=10 CR=2 TL=80\n"
    '11 TOOL CALL "HM-0022" Z S8000\n'
    "12 L X+20 Y+40 Z+10 FMAX\n13 L Z+0 F1000\n14 L X+30\n"
    "15 END PGM FINISH MM\n"
)


def test_hypermills_calls_by_name_take_its_tool_list():
    """hyperMILL calls its tools by name (TOOL CALL "…") after a `* - T… | … / DM= CR=` comment,
    and lists them all at the top: each call is its comment's T number, each tool the list's
    cutter, and the report says so; a named call without a comment gets a number of its own,
    told, which a tools table or tool= then describes."""
    from service.check.admission import prepare
    from service.check.params import CheckRequest
    from service.toolpath.cutters import tools_from_comments

    listed = tools_from_comments(HYPERMILL, 1.0)
    assert listed[4711] == Tool("ball", 10.0, corner_radius=5.0, number=4711, name="BALL-D10")
    assert (listed[815].shape, listed[815].corner_radius) == ("bull", 2.0)
    path, params = prepare(HYPERMILL.encode(), CheckRequest(grid_step=1))
    assert [t.describe() for t in path.tools] == ["ball D10", "bull-nose D10 r2"] and params.tool_radius == 5.0
    assert path.tool_sources == [
        "T4711: the post's tool comment (first called on line 7)",
        "T815: the post's tool comment (first called on line 12)",
    ]
    # the tool of each move: the ball's until the second call's line
    first_bull = int(np.nonzero(path.tool == 1)[0][0])
    assert path.line[first_bull] >= 12 and (path.tool[:first_bull] == 0).all()
    bare = "\n".join(ln for ln in HYPERMILL.splitlines() if " T4711 " not in ln and " T815 " not in ln) + "\n"
    path, _ = prepare(bare.encode(), CheckRequest(grid_step=1, tools='{"1": "ball,10", "2": "bull,10,2"}'))
    assert [t.describe() for t in path.tools] == ["ball D10", "bull-nose D10 r2"]
    assert any('TOOL CALL "HM-0010" names no T number' in w and "taken as T1" in w for w in path.warnings)
    path, _ = prepare(bare.replace('"HM-0022"', '"HM-0010"').encode(), CheckRequest(grid_step=1, tool="ball,10"))
    assert [t.describe() for t in path.tools] == ["ball D10"]  # one name, one tool: the request's


def test_heidenhain_tool_calls_take_the_table():
    """TOOL CALL n changes to T number n: a table gives each its cutter; one TOOL CALL and a
    tool_radius stand for the program's only ball, as before."""
    from service.check.admission import prepare
    from service.check.params import CheckRequest
    from service.errors import ParseError

    prog = (
        "0 BEGIN PGM TWO MM\n1 TOOL CALL 1 Z S8000\n2 L X+5 Y+40 Z+10 R0 FMAX\n3 L Z+0 F1000\n4 L X+15\n"
        "5 TOOL CALL 2 Z S9000\n6 L X+20 Y+40 Z+10 FMAX\n7 L Z+0 F1000\n8 L X+30\n9 END PGM TWO MM\n"
    )
    path, params = prepare(prog.encode(), CheckRequest(tools='{"1": "flat,10", "2": "bull,10,2"}'))
    assert [t.shape for t in path.tools] == ["flat", "bull"] and params.tool_radius == 5.0
    assert path.tool[path.line == 4].tolist() == [0] and path.tool[path.line == 8].tolist() == [1]
    with pytest.raises(ParseError) as exc:
        prepare(prog.encode(), CheckRequest(tool_radius=5.0))
    assert {i.line for i in exc.value.issues} == {2, 6}
    one = prog.split("5 TOOL CALL")[0] + "9 END PGM TWO MM\n"
    path, params = prepare(one.encode(), CheckRequest(tool_radius=5.0))
    assert [t.describe() for t in path.tools] == ["ball D10"]


HOLDER = [{"d_bottom": 30.0, "d_top": 30.0, "length": 20.0}, {"d_bottom": 30.0, "d_top": 50.0, "length": 10.0}]


def test_assembly_collisions_against_the_twin():
    """The shank, a cylinder and a widening cone of a holder swept along random moves over a
    random terrain: every segment's deepest intrusion equals the twin's (sampling + golden
    section over the model's profile), and the block maxima skip nothing that collides."""
    from service.geometry.kernels.assembly import assembly_collisions, assembly_collisions_reference, block_max

    tools = [
        tool_from_json(
            {"shape": "bull", "diameter": 10, "corner_radius": 1, "flute_length": 6, "shank_diameter": 8,
             "stickout": 12, "holder": HOLDER}
        ),
        tool_from_json({"shape": "ball", "diameter": 6, "flute_length": 4, "stickout": 9, "holder": HOLDER[:1]}),
    ]  # fmt: skip
    rng = np.random.default_rng(12)
    g = 2.5
    xs, ys = np.arange(-30, 30, g), np.arange(-30, 30, g)
    zn = rng.uniform(-15, 0, (len(ys), len(xs)))
    zn[rng.random(zn.shape) < 0.1] = -np.inf  # off the part
    A, B = segments(rng, 16)
    A[:, 2] -= 10  # low enough that the pieces above the flutes meet the terrain
    B[:, 2] -= 10
    tool_of = rng.integers(0, 2, 16)
    prims, start = [], [0]
    for tl in tools:
        prims += [p[1:] for p in tl.assembly()]
        start.append(len(prims))
    got = assembly_collisions(
        A, B, tool_of, np.array(prims), np.array(start), zn, xs[0], ys[0], g, 8, block_max(zn, 8)
    )[0]
    want = assembly_collisions_reference(A, B, tools, tool_of, zn, xs, ys)
    assert (want > 0).sum() > 5
    assert np.allclose(got, want, atol=1e-6)  # the twin's golden section: to 1e-6 on these slopes


def test_a_holder_that_dips_into_the_tangent_groove_is_a_collision_on_its_line(part):
    """A ball sent along the bottom of the tangent slot (7.5 mm deep) with the holder's face
    6 mm above its tip: the holder (30 mm) sits 1.5 mm below the block top beside the slot;
    the report fails on that line. The same pass with a long stickout is clean."""
    from cad.layout import layout
    from service.check.params import CheckParams
    from service.check.report import summarize
    from service.check.run import run_check
    from service.toolpath.model import Toolpath

    gx0, gy0, gx1, gy1 = layout(5.0)["groove.tangent"]
    xc = (gx0 + gx1) / 2
    pts = np.array([[xc, gy0 - 8, 5.0], [xc, gy0 + 10, -7.5], [xc, gy1 - 10, -7.5], [xc, gy1 + 8, 5.0]])
    lines = np.array([10, 20, 30, 40])
    for stickout, hits in ((6.0, True), (40.0, False)):
        tool = tool_from_json({"shape": "ball", "diameter": 10, "flute_length": 5.5, "shank_diameter": 9,
                               "stickout": stickout, "holder": HOLDER})  # fmt: skip
        path = Toolpath(pts, np.zeros(4, bool), np.full(4, 500.0), lines, np.zeros(4, bool), reference="tip",
                        tools=[tool], tool=np.zeros(4, np.int64))  # fmt: skip
        window = (gx0 - 20, gy0 - 5, gx1 + 20, gy1 + 5)
        res = run_check(path, CheckParams(5.0, grid_step=0.25, window=window), part)
        rep = summarize(res)
        if hits:
            # the plunge's end, the pass along the slot, the ramp's start: all at the bottom
            assert sorted(c["line"] for c in rep["collisions"]) == [20, 30, 40]
            assert all(c["depth"] == pytest.approx(1.5, abs=1e-9) for c in rep["collisions"])
            deepest = rep["collisions"][0]
            assert deepest["part"] == "holder[0]" and deepest["depth"] == pytest.approx(1.5, abs=1e-9)
            for c in rep["collisions"]:  # on the block top, beside the slot or past its ends
                assert c["z"] == pytest.approx(0.0, abs=1e-9)
                assert abs(c["x"] - xc) >= 5.0 or not gy0 <= c["y"] <= gy1
            assert rep["verdict"] == "not_certified"
        else:
            assert rep["collisions"] == []


def test_skip_tools_leaves_a_taps_moves_out(part):
    """A program whose second tool is a tap (plunging 8 mm into the part): refused with the
    tap's line and the hint; with skip_tools=2 its moves are left out (no segment joins
    across them: no gouge), the warning names T2 and its lines, and the other two tools'
    deviations are those of the program without the tap."""
    from service.check.admission import prepare
    from service.check.params import CheckRequest
    from service.check.run import run_check
    from service.check.statuses import GOUGE
    from service.errors import ParameterError, ParseError

    lines = three_tool_gcode().decode().splitlines()
    at = lines.index("T2 M6")
    tap = ["(T9 D=6. CR=0. - ZMIN=-8. - RIGHT HAND TAP)", "T9 M6", "G0 X24. Y45.", "G43 Z10. H9",
           "G1 Z-8. F200.", "G0 Z10.", "X26. Y47.", "G1 Z-8.", "G0 Z10.", "G49 G28 G91 Z0.", "G90"]  # fmt: skip
    with_tap = ("\n".join(lines[:3] + lines[3:at] + tap + lines[at:]) + "\n").encode()
    req = CheckRequest(grid_step=0.1, region="2,40,48,50")
    with pytest.raises(ParseError) as exc:
        prepare(with_tap, req)
    issue = exc.value.issues[0]
    assert issue.code == "tool-unsupported" and "skip_tools=9" in issue.message
    assert with_tap.decode().splitlines()[issue.line - 1] == "T9 M6"
    path, params = prepare(with_tap, CheckRequest(grid_step=0.1, region="2,40,48,50", skip_tools="9"))
    first = with_tap.decode().splitlines().index("T9 M6") + 1
    # the moves from G43 Z10. (G0 X24. Y45. after the G28 reaches no known position) to the last G0 Z10.
    assert path.warnings[0] == f"T9 left out as asked (skip_tools): 7 moves, lines {first + 2}-{first + 8}, not checked"
    got = run_check(path, params, part)
    want_path, _ = prepare(three_tool_gcode(), req)
    want = run_check(want_path, params, part)
    assert not (got.status == GOUGE).any()
    assert np.array_equal(got.status, want.status) and np.allclose(got.e, want.e, atol=1e-12, equal_nan=True)
    for bad, why in (("4", "not in the program"), ("T9 x", "T numbers")):
        with pytest.raises(ParameterError, match=why):
            prepare(with_tap, CheckRequest(grid_step=0.1, skip_tools=bad))
    with pytest.raises(ParameterError, match="every move"):
        prepare(with_tap, CheckRequest(grid_step=0.1, skip_tools="1,2,3,9"))
