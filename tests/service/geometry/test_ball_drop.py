"""The drop-cutter on the exact faces: its closed forms against sphere tracing on the exact
distance (the slow twin), the nominal heights (R = 0) against the sampled twin, and
closed-form heights on planes, spheres, cylinders, edges and vertices."""

import math

import numpy as np
import pytest

from cad.kinds import EDGE, FACE, VERTEX
from cad.layout import blend_radii, layout
from service.geometry.ball_drop import DropCutter, drop_cutter_reference, reachable_reference

R = 5.0


def _points(part, n, seed):
    rng = np.random.default_rng(seed)
    x0, y0, _, x1, y1, _ = part.box
    return rng.uniform(x0 - R - 2, x1 + R + 2, n), rng.uniform(y0 - R - 2, y1 + R + 2, n)


@pytest.mark.parametrize("radius", [R, 1.5])
def test_drop_agrees_with_sphere_tracing(part, radius):
    """3 000 seeded lines over and around the part: the same misses, the ball exactly
    touching (its clearance 0 to 1e-9 by the projection kernel), and the same height as the
    twin, whose bisection stops where the clearance first reaches -1e-9 along the line: a
    height off by up to 1e-9 / n_z at a contact of normal n."""
    xs, ys = _points(part, 3000, seed=7 + int(radius))
    d = part.dropper(radius).drop(xs, ys)
    z, kind, P = d.z, d.kind, d.P
    zt = drop_cutter_reference(part.projector, xs, ys, radius, part.box[5] + radius + 1, part.box[2] - 2 * radius)
    assert np.array_equal(np.isnan(z), np.isnan(zt))
    hit = ~np.isnan(z)
    assert hit.sum() > 2000
    C = np.column_stack([xs, ys, z])[hit]
    assert np.allclose(np.linalg.norm(C - P[hit], axis=1), radius, atol=1e-9)  # P on the ball
    assert np.max(np.abs(part.projector.project(C).e - radius)) < 1e-9
    nz = (C[:, 2] - P[hit, 2]) / radius
    assert np.all(np.abs(z[hit] - zt[hit]) <= 1.1e-9 / np.maximum(nz, 1e-3) + 1e-12)
    # and every kind of contact occurs
    assert {FACE, EDGE, VERTEX} <= set(kind[hit].tolist())


def test_reachability_agrees_with_the_traced_climb(part):
    """Centres just above nominal points: blocked exactly where the upward trace is blocked
    (the trace may step over a graze below REACH_PROBE_MAX^2 / 8R, so it is run with fine probes)."""
    xs, ys = _points(part, 1500, seed=3)
    ux0, uy0, ux1, uy1 = layout(R)["undercut"]  # and the block top under the overhang
    rng = np.random.default_rng(4)
    xs = np.concatenate([xs, rng.uniform(ux1 - R, ux1 + 2 * R, 500)])
    ys = np.concatenate([ys, rng.uniform(uy0, uy1, 500)])
    d = part.dropper(R)
    d0 = part.dropper(0.0).drop(xs, ys)
    hit = ~np.isnan(d0.z)
    centres = d0.P[hit] + R * d0.n[hit] + np.array([0, 0, 1e-6])
    fast = ~d.blocked(centres, 1e-7)
    slow = reachable_reference(part.projector, centres, R, part.box[5] + R + 1, probe_max=0.01)
    ok = np.abs(part.projector.project(centres).e - R) < 1e-5  # centres whose ball is free
    assert np.array_equal(fast[ok], slow[ok])
    assert 0 < fast[ok].sum() < ok.sum()


def test_nominal_heights_agree_with_the_sampled_twin(part):
    xs = np.arange(part.box[0] - 1, part.box[3] + 1, 0.7)
    ys = np.arange(part.box[1] - 1, part.box[4] + 1, 0.7)
    z, f, nn = part.nominal(xs, ys)
    nz = nn[..., 2]
    zs, fs_, nzs = part.nominal_reference(xs, ys)
    assert np.array_equal(np.isnan(z), np.isnan(zs))
    hit = ~np.isnan(z)
    assert np.max(np.abs(z[hit] - zs[hit])) < 1e-8
    # the same face, or a tie on the edge between two faces
    other = hit & (f != fs_)
    assert other.sum() < 0.001 * hit.sum()
    assert np.allclose(nz[hit & (f == fs_)], nzs[hit & (f == fs_)], atol=1e-9)


def test_closed_forms(part):
    dc = part.dropper(R)

    def drop(x, y):
        d = dc.drop([x], [y])
        return d.z[0], d.kind[0]

    # flat block top (z = 0): the centre R above it
    z, kind = drop(2.0, 100.0)
    assert z == pytest.approx(R, abs=1e-12) and kind == FACE
    # the dome's sphere: |C - centre| = rs + R
    x0, y0, x1, y1 = layout(R)["normal.blend"]
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    rs, rt, rho = blend_radii(R)
    zc = 2 * R - rs
    for dx in (0.0, 1.0, 4.0):
        z, kind = drop(cx + dx, cy)
        assert z == pytest.approx(zc + math.sqrt((rs + R) ** 2 - dx * dx), abs=1e-9)
    # the tangent slot: the ball sits on its half-cylinder bottom, touching both walls
    gx0, gy0, gx1, gy1 = layout(R)["groove.tangent"]
    z, kind = drop((gx0 + gx1) / 2, (gy0 + gy1) / 2)
    assert z == pytest.approx(-1.5 * R + R, abs=1e-9)
    # beside the sharp block's top edge (height 3R): on the edge, edge_z + sqrt(R^2 - d^2)
    bx0, by0, bx1, by1 = layout(R)["sharp.block"]
    for gap in (0.5, 2.0, 4.9):
        z, kind = drop(bx0 - gap, (by0 + by1) / 2)
        assert z == pytest.approx(3 * R + math.sqrt(R * R - gap * gap), abs=1e-9) and kind == EDGE
    # diagonally off its corner: on the vertex
    z, kind = drop(bx0 - 2.0, by0 - 2.0)
    assert z == pytest.approx(3 * R + math.sqrt(R * R - 8.0), abs=1e-9) and kind == VERTEX


def test_a_part_of_another_radius_builds_its_own_index(part):
    """Radii differ in their index: R = 2 over the small groove (radius 0.6R = 3 > 2) reaches its bottom."""
    gx0, gy0, gx1, gy1 = layout(R)["groove.small"]
    d2 = DropCutter(part.projector, 2.0)
    assert d2.drop([(gx0 + gx1) / 2], [(gy0 + gy1) / 2]).z[0] == pytest.approx(-0.6 * R + 2.0, abs=1e-9)
    z5 = part.drop([(gx0 + gx1) / 2], [(gy0 + gy1) / 2], R)
    assert z5[0] > 0  # R = 5 > 3 stays on the groove's rims


@pytest.mark.parametrize("radius", [R, 1.0, 3.3])
def test_the_dropped_ball_touches_and_never_enters(part, radius):
    """200 000 seeded lines: a missed contact would leave the ball inside the solid, so the
    clearance of every dropped centre, by the projection kernel, is exactly R."""
    xs, ys = _points(part, 200_000, seed=int(10 * radius))
    z = part.dropper(radius).drop(xs, ys).z
    hit = ~np.isnan(z)
    e = part.projector.project(np.column_stack([xs, ys, z])[hit]).e
    assert np.min(e) > radius - 1e-9 and np.max(e) < radius + 1e-9


def test_a_tilted_circle_passing_at_grazing_reach_is_touched(tmp_path):
    """A boss's rim tilted 60°: beside it the rim rises beyond the ball's reach faster than the
    sampled search's penalty grows, and its highest contact within reach is no local maximum
    of the samples (5 mm too low here before, 11 mm on a cast housing): against the twin."""
    from service.check.certify import customer_model
    from service.geometry.nominal import customer_nominal
    from tests.helpers.parts import step_of, tilted_boss

    f = tmp_path / "boss.step"
    f.write_bytes(step_of(tilted_boss()))
    m = customer_model(f)
    part = customer_nominal(m.file, m.doc["sha256"])
    rng = np.random.default_rng(11)
    xs, ys = rng.uniform(25, 50, 4000), rng.uniform(5, 35, 4000)  # around the boss's end
    for radius in (3.0, 1.5):
        z = part.dropper(radius).drop(xs, ys).z
        zt = drop_cutter_reference(part.projector, xs, ys, radius, part.box[5] + radius + 1, part.box[2] - 2 * radius)
        assert np.array_equal(np.isnan(z), np.isnan(zt))
        assert np.nanmax(np.abs(z - zt)) < 1e-6
