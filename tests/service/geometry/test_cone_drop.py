"""The drop-cutter of tapered ball mills and drills on the exact faces: against the slow twin
(the exact distance of a dense, refined sampling of the tool's lower surface — tip ball and
cone), against closed forms at the block's edge and on the dome's spherical cap, its
reachability against its own heights, the faces it refuses, and against OpenCAMLib's
ConeCutter and BallConeCutter on the part's STL."""

import math

import numpy as np
import pytest

from service.geometry.flat_drop import tool_clearance, tool_drop_reference
from service.toolpath.cutters import Tool, tool_from_json
from tests.helpers.opencamlib import agrees_with_opencamlib

TAPER_5 = tool_from_json({"shape": "tapered", "tip_radius": 1.0, "taper_angle": 5.0, "flute_length": 30.0})
TAPER_15 = tool_from_json({"shape": "tapered", "tip_radius": 0.5, "taper_angle": 15.0, "flute_length": 12.0})
DRILL_60 = Tool("drill", 8.0, point_angle=60.0)
SPOT_90 = Tool("drill", 10.0, point_angle=90.0)
TOOLS = [TAPER_5, TAPER_15, DRILL_60]
IDS = ["taper-5", "taper-15", "drill-60"]
DELTA = 1e-8


def _edge_tolerance(part) -> float:
    """The B-rep's largest edge tolerance (1.8e-6 mm on the part's intersection edges): within
    it of an edge the solid's side is the classifier's guess — OpenCascade's and the
    projection's agree — so a clearance against an edge is known only to it."""
    from OCP.BRep import BRep_Tool
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    ex, tol = TopExp_Explorer(part.part.shape, TopAbs_EDGE), 0.0
    while ex.More():
        tol = max(tol, BRep_Tool.Tolerance_s(TopoDS.Edge_s(ex.Current())))
        ex.Next()
    return tol


_GRID: dict[str, tuple] = {}


def _grid_contacts(part, tool):
    """The tool dropped on a 0.37 mm grid over the part (once per tool for the module): the
    points, heights, contacts, which are on the rim, which on the cone and their supports."""
    key = repr(tool)
    if key not in _GRID:
        d = part.tool_dropper(tool)
        X, Y = np.meshgrid(np.arange(0.0, 200.0, 0.37), np.arange(0.0, 200.0, 0.37))
        xs, ys = X.ravel(), Y.ravel()
        z, P, _, _ = d.contacts(xs, ys)
        dist = np.hypot(P[:, 0] - xs, P[:, 1] - ys)
        cone = np.isfinite(z) & (dist > tool.row()[4] + 1e-9)
        rim = cone & (dist >= tool.rho_max - 1e-6)
        sel = np.nonzero(cone)[0]
        _GRID[key] = (xs, ys, z, P, rim, sel, part.projector.project(P[sel]).support)
    return _GRID[key]


def _profile_points(part, tool, per_kind=6):
    """Points where the tool is held by its cone or its rim (not its tip ball), a few per
    kind of contact (face, edge, vertex, rim), picked from a 0.37 mm grid over the part,
    with the tool's heights, contacts and their supports."""
    d = part.tool_dropper(tool)
    xs, ys, z, P, rim, sel, support = _grid_contacts(part, tool)
    rng = np.random.default_rng(3)
    pick = [rng.choice(sel[support == s], min(per_kind, (support == s).sum()), replace=False)
            for s in np.unique(support)]  # fmt: skip
    if rim.any():
        pick.append(rng.choice(np.nonzero(rim)[0], min(per_kind, rim.sum()), replace=False))
    i = np.unique(np.concatenate(pick))
    return xs[i], ys[i], z[i] - d.r, P[i], np.isin(i, np.nonzero(rim)[0])


@pytest.mark.parametrize("tool", TOOLS, ids=IDS)
def test_heights_agree_with_the_exact_twin(part, tool):
    """Where the cone or the rim holds the tool: the contact it reports lies on the solid
    (exact distance 0) and on the tool's lower surface at our height — so any lower and the
    tool enters — and 1e-8 mm above our height the twin finds the tool free (within the
    B-rep's edge tolerance of an edge). Our height is then the twin's to 1e-8 mm on faces."""
    from cad.kinds import FACE

    xs, ys, tips, P, _ = _profile_points(part, tool)
    assert len(xs) >= 12
    proj = part.projector.project(P)
    assert np.max(np.abs(proj.e)) < 1e-9
    rho = np.hypot(P[:, 0] - xs, P[:, 1] - ys)
    surface = tips + np.array([tool.height(r) for r in rho])
    assert np.max(np.abs(surface - P[:, 2])) < 1e-9
    edge_tol = _edge_tolerance(part)
    assert edge_tol < 1e-5
    for x, y, t, s in zip(xs, ys, tips, proj.support, strict=True):
        above = tool_clearance(part.projector, tool, x, y, t + DELTA)
        assert above >= (-1e-11 if s == FACE else -edge_tol), (x, y, t, s, above)


def test_bisection_twin_finds_the_same_height(part):
    """The twin's own bisection, a millimetre either side, where the cone holds the tool on a
    face: the same height to 1e-8 mm."""
    from cad.kinds import FACE

    xs, ys, tips, P, _ = _profile_points(part, TAPER_15, per_kind=3)
    on_face = np.nonzero(part.projector.project(P).support == FACE)[0][:2]
    assert len(on_face) == 2
    for i in on_face:
        t = tool_drop_reference(part.projector, TAPER_15, xs[i], ys[i], tips[i] - 1.0, tips[i] + 1.0)
        assert abs(t - tips[i]) < 1e-8


def test_closed_forms_at_the_block_edge_and_on_the_cap(part):
    """The block's outer edge (top z = 0, its side vertical, nothing beyond): the axis d
    outside it, the tool's tip stands h(d) below the top, ball, cone and all, until the rim.
    The dome's cap (a sphere of radius rs about c): a 90° spot drill beside it touches it on
    its circle of 45° slope, at rs sin α above the centre, so its tip is c_z + rs sin α -
    (|w| - rs cos α) / tan α."""
    x0, y = part.box[0], 100.0
    for tool in TOOLS:
        d_out = np.linspace(0.0, tool.rho_max - 1e-3, 60)
        got = part.tool_dropper(tool).tips(x0 - d_out, np.full(len(d_out), y))
        want = -np.array([tool.height(r) for r in d_out])
        assert np.max(np.abs(got - want)) < 1e-9, tool.describe()
    fs = part.projector.fs
    sph = int(np.nonzero(part.face_ids == "normal.blend:cap")[0][0])
    c, rs = fs.frame[sph, 0], fs.prm[sph, 0]
    a = math.radians(45.0)
    d = part.tool_dropper(SPOT_90)
    w = np.linspace(rs * math.cos(a) + 0.2, rs * math.cos(a) + 1.4, 25)
    z, P, _, _ = d.contacts(c[0] + w, np.full(len(w), c[1]))
    on_cap = part.projector.project(P).face == sph
    assert on_cap.sum() > 20
    want = c[2] + rs * math.sin(a) - (w - rs * math.cos(a)) / math.tan(a)
    assert np.max(np.abs((z - d.r - want)[on_cap])) < 1e-9


def test_inside_a_nurbs_patch_as_steep_as_its_cone(part):
    """A 150° point's cone (n_z = sin 75°) has the slope of the smooth feature's ruled NURBS
    patch on a band of it: there its contacts are inside the patch, found on the patch's grid
    and refined by Newton. Where the patch holds it, the contact is on the patch with the
    cone's normal, on the tool's cone, and the twin finds the tool free 1e-8 mm above and
    blocked 1e-8 mm below."""
    from cad.kinds import FACE, NURBS

    drill = Tool("drill", 6.0, point_angle=150.0)
    d = part.tool_dropper(drill)
    X, Y = np.meshgrid(np.arange(68.0, 132.0, 0.37), np.arange(104.0, 149.0, 0.37))  # over the ruled patch
    xs, ys = X.ravel(), Y.ravel()
    z, P, n, _ = d.contacts(xs, ys)
    hit = np.nonzero(np.isfinite(z))[0]
    proj = part.projector.project(P[hit])
    inside = hit[(part.projector.fs.kind[proj.face] == NURBS) & (proj.support == FACE)]
    rho = np.hypot(P[inside, 0] - xs[inside], P[inside, 1] - ys[inside])
    inside = inside[(rho > 1e-6) & (rho < drill.rho_max - 1e-6)]  # the cone's: not the point's, nor the rim's
    assert len(inside) > 30
    a = math.radians(75.0)
    assert np.allclose(n[inside, 2], math.sin(a), atol=1e-7)  # the patch's normal at the contact: the cone's
    tips = z - d.r
    assert np.max(np.abs(P[inside, 2] - tips[inside] - np.hypot(P[inside, 0] - xs[inside], P[inside, 1] - ys[inside])
                         / math.tan(a))) < 1e-9  # fmt: skip
    for i in np.random.default_rng(4).choice(inside, 8, replace=False):
        assert tool_clearance(part.projector, drill, xs[i], ys[i], tips[i] + DELTA) >= -1e-11
        assert tool_clearance(part.projector, drill, xs[i], ys[i], tips[i] - DELTA) < 0


def test_refuses_a_tilted_torus():
    """A torus whose axis is not vertical (a solid of the real kernel): its contacts with the
    cone are not in the kernel's list, and the tool is refused with the face named, rather
    than dropped short."""
    import cadquery as cq

    from service.geometry.ball_drop import DropCutter
    from service.geometry.cone_drop import ConeDropper
    from service.geometry.projection import Projector

    s = cq.Solid.makeTorus(10.0, 2.0, pnt=cq.Vector(0, 0, 0), dir=cq.Vector(0, 0.5, 1))
    pr = Projector([f.wrapped for f in s.Faces()], s.wrapped)
    with pytest.raises(ValueError, match="torus with a tilted axis"):
        ConeDropper(pr, SPOT_90, DropCutter(pr, 0.0), DropCutter(pr, 0.0))


def test_reachability_of_the_tool_agrees_with_its_heights(part):
    """Placed touching nominal points with its matching normal (its tip ball, or its rim
    where the surface is steeper than its cone): blocked exactly where the tool dropped
    there stops above the placement; free on the flat top far from walls."""
    rng = np.random.default_rng(5)
    x0, y0, _, x1, y1, _ = part.box
    xs, ys = rng.uniform(x0, x1, 400), rng.uniform(y0, y1, 400)
    nom = part.dropper(0.0).drop(xs, ys)
    hit = np.isfinite(nom.z)
    for tool in TOOLS:
        d = part.tool_dropper(tool)
        tips = d.touching(nom.P[hit], nom.n[hit])
        blocked = d.blocked(tips, 1e-6)
        stops = d.tips(tips[:, 0], tips[:, 1])
        assert np.array_equal(blocked, stops > tips[:, 2] + 1e-6)
        assert (~blocked).sum() > 100
        assert np.max(np.abs(stops[~blocked] - tips[~blocked, 2])) <= 1e-6


@pytest.mark.parametrize("tool", [DRILL_60, TAPER_15], ids=["ConeCutter", "BallConeCutter"])
def test_agrees_with_opencamlib_on_the_stl(part, tool, tmp_path):
    """OpenCAMLib's BatchDropCutter with its ConeCutter (the drill) and BallConeCutter (the
    tapered ball) on the part's STL at 0.002 mm (tests/service/opencamlib.py): the tip heights
    agree within the mesh's chordal error along the contact normal; where they do not, the
    exact twin halfway between sides with ours."""
    print(agrees_with_opencamlib(part, tool, 0.002, tmp_path))


def test_technique_a_with_a_tapered_ball_checks_clean_in_the_groove(part):
    """Technique a with a tapered ball (tip radius 1, 5°, flutes 30) over the tangent groove,
    written as G-code (its tool given with the request: no post's comment carries a flute
    length) and checked back: no gouge, no excess — its passes include those where its tip is
    at a wall's foot and its cone at the wall's top — and what it leaves unreachable is the
    groove's foot along its walls, where the cone stands off them."""
    from service.check.admission import prepare
    from service.check.params import CheckRequest
    from service.check.run import run_check
    from service.check.statuses import EXCESS, GOUGE, IN_BAND, UNREACHABLE
    from service.toolpath.formats.gcode import write_gcode
    from service.toolpath.generate.files import generate
    from service.toolpath.generate.params import GenerateParams

    window, region = (78.0, 150.0, 102.0, 200.0), "80,152,100,198"
    gp = GenerateParams(tool_shape="tapered", tool_radius=1.0, taper_angle=5.0, flute_length=30.0, window=window,
                        scallop=0.02)  # fmt: skip
    tp = generate(part, gp)
    assert tp.tools[0].describe() == TAPER_5.describe()
    req = CheckRequest(grid_step=0.1, region=region, tool="tapered,1,5,30", scallop=0.02)
    path, params = prepare(write_gcode(tp).encode(), req)
    res = run_check(path, params, part)
    assert not (res.status == GOUGE).any() and not (res.status == EXCESS).any()
    assert np.mean(res.status == IN_BAND) > 0.9
    face = part.face_ids[np.maximum(res.face, 0)].astype(str)
    walls = np.char.startswith(face, "groove.tangent:wall") | np.char.startswith(face, "groove.tangent:end")
    assert (res.status[walls] == UNREACHABLE).mean() > 0.85  # the cone cannot lie against a vertical wall
    unreachable = set(face[res.status == UNREACHABLE])
    assert unreachable <= {"block:top", "groove.tangent:bottom", "groove.tangent:end:+y", "groove.tangent:end:-y",
                           "groove.tangent:wall:+x", "groove.tangent:wall:-x"}  # fmt: skip


def test_technique_a_with_a_drill_leaves_its_cusp(part):
    """Technique a with a 60° drill at a 1 mm step-over on the block top: no gouge, and the
    cusp between passes is its cone's closed form, (s / 2) / tan 30°."""
    from service.check.admission import prepare
    from service.check.params import CheckRequest
    from service.check.run import run_check
    from service.check.statuses import GOUGE
    from service.toolpath.formats.gcode import write_gcode
    from service.toolpath.generate.files import generate
    from service.toolpath.generate.params import GenerateParams

    window = (5.0, 33.0, 21.0, 44.0)  # the block top, 4 mm or more from its edge and from features
    gp = GenerateParams(tool_shape="drill", tool_radius=4.0, point_angle=60.0, step_over=1.0, window=window)
    tp = generate(part, gp)
    assert tp.tools[0].describe() == DRILL_60.describe()
    path, params = prepare(write_gcode(tp).encode(), CheckRequest(grid_step=0.05, region="9,36,17,41"))
    assert path.tools[0].describe() == DRILL_60.describe()  # read back from the Fusion-style comment
    res = run_check(path, params, part)
    assert not (res.status == GOUGE).any()
    assert np.nanmax(res.e) == pytest.approx(0.5 / math.tan(math.radians(30.0)), abs=1e-6)
