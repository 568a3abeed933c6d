"""The drop-cutter of flat and bull-nose end mills on the exact faces: against the slow twin
(the exact distance of a dense, refined sampling of the tool's lower surface), against
closed forms on a cylinder and a sphere, its reachability against its own heights, and
against OpenCAMLib's CylCutter and BullCutter on the part's STL."""

import numpy as np
import pytest

from cad.layout import layout
from service.geometry.flat_drop import tool_clearance, tool_drop_reference
from service.toolpath.cutters import Tool
from tests.helpers.opencamlib import agrees_with_opencamlib

FLAT = Tool(shape="flat", diameter=10.0)
BULL = Tool(shape="bull", diameter=10.0, corner_radius=2.0)
SMALL_BULL = Tool(shape="bull", diameter=6.0, corner_radius=1.0)
DELTA = 1e-8


def _tricky_points(part):
    """Seeded points over the part, and the places that test a disc: wall tops (the
    cuboids), the exact-fit slot, the tetrahedron's apex, the butterfly, the grooves."""
    rng = np.random.default_rng(11)
    x0, y0, _, x1, y1, _ = part.box
    pts = list(zip(rng.uniform(x0 - 3, x1 + 3, 10), rng.uniform(y0 - 3, y1 + 3, 10), strict=True))
    pts += [(131.0, 165.0), (28.68, 28.0), (86.2, 75.0), (72.0, 176.0), (90.0, 170.0), (113.0, 176.0)]
    pts += [(40.0, 82.0), (40.0, 126.2), (150.0, 126.0), (100.0, 126.0)]
    return np.array(pts)


@pytest.mark.parametrize("tool", [FLAT, BULL, SMALL_BULL], ids=["flat", "bull", "bull-small"])
def test_heights_agree_with_the_exact_twin(part, tool):
    """At each point the tool 1e-8 mm above our height is free, by the twin's exact
    clearance, and at our height it touches the solid: the contact point it reports lies on
    the solid (exact distance 0) and on the tool's surface (on its corner ball of centre C,
    itself within the flat disc) — so any lower and the tool enters. Our height is then the
    twin's to 1e-8 mm."""
    d = part.tool_dropper(tool)
    pts = _tricky_points(part)
    z, P, _, C = d.contacts(pts[:, 0], pts[:, 1])
    tips = z - d.r
    assert np.all(np.isfinite(tips))
    assert np.max(np.abs(part.projector.project(P).e)) < 1e-9
    ball = np.column_stack([C, z])
    assert np.max(np.abs(np.linalg.norm(P - ball, axis=1) - d.r)) < 1e-9
    assert np.all(P[:, 2] <= z + 1e-12)  # the lower half of the ball: the tool's underside
    assert np.all(np.hypot(*(C - pts).T) <= d.rho * (1 + 1e-12))
    for (x, y), t in zip(pts, tips, strict=True):
        above = tool_clearance(part.projector, tool, x, y, t + DELTA)
        assert above >= -1e-11, (x, y, t, above)


def test_bisection_twin_finds_the_same_height(part):
    """The twin's own bisection, from a bracket a millimetre either side, on two points."""
    d = part.tool_dropper(BULL)
    for x, y in [(40.0, 82.0), (100.0, 126.0)]:
        t = float(d.tips([x], [y])[0])
        assert abs(tool_drop_reference(part.projector, BULL, x, y, t - 1.0, t + 1.0) - t) < 1e-8


def test_closed_forms_on_a_cylinder_and_a_sphere(part):
    """The convex cylinder (axis X at y = 126.21, z = -45, radius 60, top z = 15) and the
    normal-blend cap (a sphere of radius 20 about (40, 75, -10)): a disc of radius rho of
    corner balls r stands, off the top line by w, at the offset surface's height at w - rho."""
    fs = part.projector.fs
    cyl = int(np.nonzero(part.face_ids == "smooth:convex")[0][0])
    oy, oz, rc = fs.frame[cyl, 0, 1], fs.frame[cyl, 0, 2], fs.prm[cyl, 0]
    sph = int(np.nonzero(part.face_ids == "normal.blend:cap")[0][0])
    c, rs = fs.frame[sph, 0], fs.prm[sph, 0]
    w = np.linspace(-9.0, 9.0, 37)
    for tool in (FLAT, BULL, SMALL_BULL):
        d = part.tool_dropper(tool)
        r = tool.corner_radius
        rho = tool.R - r
        got = d.tips(np.full(len(w), 40.0), oy + w)
        want = oz + np.sqrt((rc + r) ** 2 - np.maximum(0.0, np.abs(w) - rho) ** 2) - r
        assert np.max(np.abs(got - want)) < 1e-9
        got = d.tips(c[0] + w, np.full(len(w), c[1]))
        want = c[2] + np.sqrt((rs + r) ** 2 - np.maximum(0.0, np.abs(w) - rho) ** 2) - r
        assert np.max(np.abs(got - want)) < 1e-9


def test_bull_on_the_block_top_and_a_flat_at_a_wall_top(part):
    """Closed forms at the block's outer edge (top z = 0, the side vertical), the axis d
    past it: a flat end stays at 0 while its disc holds any of the top; a bull-nose's
    corner rolls over the edge once d > rho, its tip r - sqrt(r^2 - (d - rho)^2) below."""
    x0 = part.box[0]
    y = 100.0
    d_out = np.linspace(0.0, 4.9, 50)  # axis outside the block by d
    flat = part.tool_dropper(FLAT).tips(x0 - d_out, np.full(len(d_out), y))
    assert np.max(np.abs(flat - 0.0)) < 1e-12
    bull = part.tool_dropper(BULL).tips(x0 - d_out, np.full(len(d_out), y))
    r, rho = BULL.corner_radius, BULL.R - BULL.corner_radius
    want = np.where(d_out <= rho, 0.0, np.sqrt(np.maximum(0.0, r * r - (d_out - rho) ** 2)) - r)
    assert np.max(np.abs(bull - want)) < 1e-9


def test_reachability_of_the_tool_agrees_with_its_heights(part):
    """The tool placed touching nominal points with its matching normal: blocked exactly
    where the tool dropped there stops above the placement (the same kernel's two entry
    points), and the undercut's floor is blocked."""
    rng = np.random.default_rng(5)
    x0, y0, _, x1, y1, _ = part.box
    xs, ys = rng.uniform(x0, x1, 600), rng.uniform(y0, y1, 600)
    nom = part.dropper(0.0).drop(xs, ys)
    hit = np.isfinite(nom.z)
    # the block top under the undercut's overhang (its slope rises from x0 + 6R to x1)
    ux0, uy0, ux1, uy1 = layout(5.0)["undercut"]
    floor = np.column_stack([np.linspace(ux0 + 30.2, ux1 - 0.2, 20), np.full(20, (uy0 + uy1) / 2), np.zeros(20)])
    P = np.vstack([nom.P[hit], floor])
    n = np.vstack([nom.n[hit], np.tile([0.0, 0.0, 1.0], (20, 1))])
    for tool in (FLAT, BULL):
        d = part.tool_dropper(tool)
        tips = d.touching(P, n)
        blocked = d.blocked(tips, 1e-6)
        stops = d.tips(tips[:, 0], tips[:, 1])
        assert np.array_equal(blocked, stops > tips[:, 2] + 1e-6)
        assert blocked[-20:].all()  # under the overhang
        assert (~blocked).sum() > 100


def test_placed_on_a_convex_surface_the_tool_comes_down_to_its_place(part):
    """On the convex cylinder and the dome's cap, the tool placed touching a point with its
    matching normal (its uphill corner there) is free from above: dropped over the
    placement it stops exactly there, and it is not blocked."""
    fs = part.projector.fs
    cyl = int(np.nonzero(part.face_ids == "smooth:convex")[0][0])
    oy, oz, rc = fs.frame[cyl, 0, 1], fs.frame[cyl, 0, 2], fs.prm[cyl, 0]
    sph = int(np.nonzero(part.face_ids == "normal.blend:cap")[0][0])
    c, rs = fs.frame[sph, 0], fs.prm[sph, 0]
    a = np.radians(np.linspace(-15.0, 15.0, 13))
    P = np.vstack([
        np.column_stack([np.full(len(a), 40.0), oy + rc * np.sin(a), oz + rc * np.cos(a)]),
        np.column_stack([c[0] + rs * np.sin(a), np.full(len(a), c[1]), c[2] + rs * np.cos(a)]),
    ])  # fmt: skip
    n = np.vstack([np.column_stack([np.zeros(len(a)), np.sin(a), np.cos(a)]),
                   np.column_stack([np.sin(a), np.zeros(len(a)), np.cos(a)])])  # fmt: skip
    for tool in (FLAT, BULL, SMALL_BULL):
        d = part.tool_dropper(tool)
        tips = d.touching(P, n)
        assert np.max(np.abs(d.tips(tips[:, 0], tips[:, 1]) - tips[:, 2])) < 1e-9
        assert not d.blocked(tips, 1e-6).any()


@pytest.mark.parametrize("tool", [FLAT, BULL], ids=["CylCutter", "BullCutter"])
def test_agrees_with_opencamlib_on_the_stl(part, tool, tmp_path):
    """OpenCAMLib's BatchDropCutter with its CylCutter and BullCutter on the part's STL at
    0.002 mm (tests/service/opencamlib.py): the tip heights agree within the mesh's chordal
    error along the contact normal, but where OpenCAMLib's tool stops on a wall it only grazes
    (a tool side exactly R from a wall: the test part puts walls at multiples of R); there
    the exact twin halfway between says the tool is free, so OpenCAMLib's is the wrong one."""
    print(agrees_with_opencamlib(part, tool, 0.002, tmp_path))


@pytest.mark.parametrize("tool", [FLAT, BULL], ids=["flat", "bull"])
def test_technique_a_with_the_tool_checks_clean(part, tool):
    """Technique a with a flat or bull-nose end, written as a Fusion-style G-code program
    (its tool in the comments) and checked back: no gouge, the block top within hc (the
    flat step-over of the tool's own profile), and the inside of the tangent groove (radius
    R: a ball of R fits it exactly) unreachable for the tool's flat bottom, where the ball's
    path is in the band."""
    from service.check.admission import prepare
    from service.check.params import CheckRequest
    from service.check.run import run_check
    from service.check.statuses import GOUGE, IN_BAND, UNREACHABLE
    from service.toolpath.formats.gcode import write_gcode
    from service.toolpath.generate.files import generate
    from service.toolpath.generate.params import GenerateParams

    window, region = (78.0, 150.0, 102.0, 200.0), "80,152,100,198"
    gp = GenerateParams(tool_shape=tool.shape, corner_radius=tool.corner_radius, window=window)
    data = write_gcode(generate(part, gp)).encode()
    path, params = prepare(data, CheckRequest(grid_step=0.1, region=region))
    assert path.tools[0].describe() == tool.describe()
    res = run_check(path, params, part)
    face = part.face_ids[np.maximum(res.face, 0)]  # the machined point's nearest face
    assert not (res.status == GOUGE).any()
    top = (face == "block:top") & (res.status != UNREACHABLE)
    assert top.sum() > 10_000 and np.nanmax(res.e[top]) <= gp.scallop + 1e-9

    def in_groove(r):  # the groove's inside, away from its rims and ends
        x, y = r.xs[r.ij[:, 1]], r.ys[r.ij[:, 0]]
        return (x > 86) & (x < 94) & (y > 160) & (y < 190)

    inside = in_groove(res)
    assert inside.sum() > 5_000 and (res.status[inside] == UNREACHABLE).all()
    ball = generate(part, GenerateParams(window=window))
    ball_path, ball_params = prepare(
        write_gcode(ball).encode(), CheckRequest(grid_step=0.1, region=region, tool_radius=5.0)
    )
    ball_res = run_check(ball_path, ball_params, part)
    assert np.mean(ball_res.status[in_groove(ball_res)] == IN_BAND) > 0.95


def test_technique_a_with_a_bull_nose_fits_its_step_over_to_the_dome(part):
    """Technique a with a bull-nose over a quarter of the dome (plane, concave torus, sphere):
    the step-over is fitted pass by pass to the cusp the two swept tools leave, so the check
    finds no excess (what is above the band is only what the tool cannot reach) and no gouge,
    where the flat step-over of the tool's plane (6.4 mm) leaves millimetre cusps on the
    slopes."""
    from service.check.admission import prepare
    from service.check.params import CheckRequest
    from service.check.run import run_check
    from service.check.statuses import EXCESS, GOUGE, IN_BAND
    from service.toolpath.formats.gcode import write_gcode
    from service.toolpath.generate.files import generate
    from service.toolpath.generate.params import GenerateParams

    window, region = (40.0, 75.0, 62.0, 97.0), "42,77,58,93"
    gp = GenerateParams(tool_shape="bull", corner_radius=2.0, window=window)
    fitted = generate(part, gp)
    flat = generate(part, GenerateParams(**{**gp.__dict__, "curvature_aware": False}))
    results = {}
    for name, tp in (("fitted", fitted), ("flat", flat)):
        path, params = prepare(write_gcode(tp).encode(), CheckRequest(grid_step=0.1, region=region))
        assert path.tools[0].describe() == BULL.describe()
        results[name] = run_check(path, params, part)
    res = results["fitted"]
    assert not (res.status == GOUGE).any()
    assert not (res.status == EXCESS).any(), np.nanmax(res.e[res.status == EXCESS])
    assert np.mean(res.status == IN_BAND) > 0.95
    assert np.mean(results["flat"].status == EXCESS) > 0.3  # what the plane's step-over leaves
    ys = np.unique(np.round(fitted.points[:, 1], 9))
    assert len(ys) < 4 * len(np.unique(np.round(flat.points[:, 1], 9))) + 60
