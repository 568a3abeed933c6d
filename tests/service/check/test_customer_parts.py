"""Checks against a customer's own model (service.check.certify.customer_model, geometry.nominal.
customer_nominal), on parts built here with CadQuery: a drop-cutter finishing path over each
checks with the machined height equal to a brute force of the swept ball and the deviation
equal to OpenCascade's signed distance to the exact solid; the same path 0.05 mm lower shows
its gouges; a program zero elsewhere on the model (origin) gives the same deviations."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cad.customer import read_customer_part
from service.check.admission import part_of, prepare
from service.check.certify import customer_model
from service.check.params import CheckParams, CheckRequest
from service.check.run import run_check
from service.check.statuses import EXCESS, GOUGE, IN_BAND
from service.errors import ParameterError
from service.geometry.nominal import customer_nominal
from tests.helpers.exact import occ_signed_distance, swept_ball_low
from tests.helpers.parts import free_form, labelled_step, plate, revolved_and_extruded, torus_ring
from tests.helpers.toolpaths import STEP_OVER, drop_path, path_of

R = 3.0
PARTS = {"free_form": free_form, "plate": plate, "torus_ring": torus_ring, "swept": revolved_and_extruded}


@pytest.fixture(scope="module", params=sorted(PARTS))
def model(request, tmp_path_factory):
    name = request.param
    f = tmp_path_factory.mktemp(name) / f"{name}.step"
    f.write_bytes(labelled_step(PARTS[name](), {0: "first:face", 1: "first:next"}))
    return customer_model(f)


@pytest.fixture(scope="module")
def finishing(model):
    """The part and its drop-cutter finishing path (made once per part)."""
    part = customer_nominal(model.file, model.doc["sha256"])
    return part, drop_path(part, R)


def check(model, pts, origin=(0.0, 0.0, 0.0)):
    """The check of tip points `pts` (program coordinates) against the model placed at origin."""
    req = CheckRequest(tool_radius=R, part=model.doc["id"], origin=",".join(map(str, origin)))
    ref = part_of(req, R, model.doc)
    part = customer_nominal(model.file, ref.sha256, ref.origin)
    return run_check(path_of(pts), CheckParams(tool_radius=R, grid_step=0.5, part=ref), part), part


def test_a_drop_cutter_path_checks_exactly_against_the_swept_ball_and_opencascade(model, finishing):
    part, pts = finishing
    res, _ = check(model, pts)
    e, st = res.e, res.status
    assert (st != GOUGE).all() and np.nanmin(e) > -1e-3  # the moves' chords only
    rng = np.random.default_rng(5)
    centres = pts + [0.0, 0.0, R]
    shape = read_customer_part(Path(model.file).read_bytes()).shape  # the model itself, as sent
    for k in rng.choice(np.nonzero(np.isfinite(e))[0], 25, replace=False):
        j, i = res.ij[k]
        x, y, z = res.xs[i], res.ys[j], res.z_machined[j, i]
        assert z == pytest.approx(swept_ball_low(x, y, centres, R), abs=1e-6)
        assert e[k] == pytest.approx(occ_signed_distance(shape, (x, y, z)), abs=1e-6)


def test_the_same_path_lower_shows_its_gouges(model, finishing):
    """0.05 mm lower: the machined surface is the same one 0.05 lower, every deviation moves by
    at most that much (a distance is 1-Lipschitz), and under the passes, where the ball touched
    the part, the surface is gouged by up to the whole 0.05 (on walls the same drop moves a
    point along the face, and between passes the cusps, 0.042 high here, stay in the band)."""
    _, pts = finishing
    at, _ = check(model, pts)
    low, _ = check(model, pts - [0.0, 0.0, 0.05])
    # (where the passes made the surface: at the side faces' foot, the grazing rim of the
    # ball plunging beside the part is as exact as the condition of √(R² - d²), 4e-7 here)
    made = at.z_machined > at.part.box[2]
    assert np.abs(low.z_machined[made] - (at.z_machined[made] - 0.05)).max() < 1e-9
    d = (low.e - at.e)[made[at.ij[:, 0], at.ij[:, 1]]]
    assert np.nanmax(np.abs(d)) <= 0.05 + 1e-9
    assert np.nanmin(low.e) == pytest.approx(-0.05, abs=2e-3)
    on_passes = np.isin(low.ij[:, 0], np.nonzero(np.isclose((low.ys - low.ys[0]) % STEP_OVER, 0))[0])
    judged = on_passes & np.isin(low.status, (IN_BAND, EXCESS, GOUGE))
    assert (low.status[judged] == GOUGE).mean() > 0.6
    assert (low.status[low.e < -0.01 - 1e-9] == GOUGE).all()


def test_a_program_zero_elsewhere_gives_the_same_deviations(model, finishing):
    """The program written from a zero at `origin` on the model: the same machined surface."""
    origin = (12.5, -7.0, 4.0)
    part, pts = finishing
    here, _ = check(model, pts)
    there, moved = check(model, pts - origin, origin)
    assert moved.box == pytest.approx(np.subtract(part.box, origin * 2))
    assert len(there.e) == len(here.e)
    assert np.nanmax(np.abs(there.e - here.e)) < 1e-9


def test_features_are_the_parts_own(model):
    req = CheckRequest(tool_radius=R, part=model.doc["id"], features="first")
    program = b"G21 G90\nG0 X0 Y0 Z50\nG1 X10 F100\n"
    _, params = prepare(program, req, model=model.doc)
    assert params.features == ("first",) and params.part.features == ("first", "part")
    with pytest.raises(ParameterError, match="unknown feature 'dome': one of first, part"):
        prepare(program, dataclasses.replace(req, features="dome"), model=model.doc)
    with pytest.raises(ParameterError, match="no part"):
        prepare(program, dataclasses.replace(req, part="0" * 32), model=model.doc)
    with pytest.raises(ParameterError, match="part_tool_radius"):
        prepare(program, dataclasses.replace(req, part_tool_radius=5.0), model=model.doc)


def test_technique_a_on_a_customers_part_lifts_over_its_through_hole(tmp_path):
    """The reference finishing path (technique a) on a plate with a through hole: where the
    ball touches nothing (over the hole) it lifts, crosses by rapids and comes down again, and
    the check finds no gouge (a straight feed across the hole cut its walls before)."""
    from service.toolpath.generate.files import generate
    from service.toolpath.generate.params import GenerateParams

    f = tmp_path / "plate.step"
    f.write_bytes(labelled_step(plate(), {}))
    model = customer_model(f)
    part = customer_nominal(model.file, model.doc["sha256"])
    path = generate(part, GenerateParams(tool_radius=R, scallop=0.05, window=(80.0, 25.0, 100.0, 55.0)))
    assert path.rapid.sum() >= 4  # a lift and a crossing at least on each pass over the hole
    ref = part_of(CheckRequest(tool_radius=R, part=model.doc["id"], region="80,25,100,55"), R, model.doc)
    res = run_check(path, CheckParams(tool_radius=R, grid_step=0.25, part=ref, window=(80.0, 25.0, 100.0, 55.0)), part)
    assert (res.status != GOUGE).all() and np.nanmin(res.e) > -0.01
