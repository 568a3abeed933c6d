"""Customer parts over HTTP against a real server: a STEP file sent as the raw body or from a
form, described by a worker (unit, box, faces by kind, validity), kept, listed, downloaded as
sent, deleted; the same file twice is the same part; a file that is not one part is a 4xx
saying why, and nothing is kept of it. The command line's `millcert part` on the same store."""

import json

import httpx
import pytest

from tests.helpers.cli import millcert
from tests.helpers.http import assert_problem
from tests.helpers.parts import free_form, labelled_step, plate, step_of, torus_ring
from tests.helpers.toolpaths import drop_path, gcode_of


@pytest.fixture(scope="module")
def plate_step() -> bytes:
    return step_of(plate())


def test_a_part_is_added_described_listed_downloaded_and_deleted(client, plate_step):
    r = client.post("/v1/parts", content=plate_step, params={"name": "plate.step"},
                    headers={"content-type": "application/step"})  # fmt: skip
    assert r.status_code == 201, r.text
    part = r.json()
    pid = part["id"]
    assert r.headers["location"] == f"/v1/parts/{pid}"
    assert (part["name"], part["unit"], part["faces"], part["solids"], part["valid"]) == ("plate.step", "millimetre",
                                                                                          19, 1, True)  # fmt: skip
    assert part["faces_by_kind"] == {"cylinder": 6, "plane": 12, "sphere": 1}
    assert part["box"] == pytest.approx([0, 0, 0, 120, 80, 25], abs=1e-6) and len(part["face_ids"]) == 19
    again = client.post("/v1/parts", content=plate_step, headers={"content-type": "application/octet-stream"})
    assert again.status_code == 200 and again.json()["id"] == pid  # the same file: the same part
    assert pid in {p["id"] for p in client.get("/v1/parts").json()["items"]}
    assert client.get(f"/v1/parts/{pid}").json()["face_ids"] == part["face_ids"]
    model = client.get(f"/v1/parts/{pid}/model.step")
    assert model.status_code == 200 and model.content == plate_step
    assert model.headers["content-type"].startswith("application/step")
    stl = client.get(f"/v1/parts/{pid}/model.stl", params={"tolerance": 0.05})
    assert stl.status_code == 200 and stl.content.startswith(b"millcert binary STL, units mm")
    n = int.from_bytes(stl.content[80:84], "little")
    assert n > 100 and len(stl.content) == 84 + 50 * n
    picture = client.get(f"/v1/parts/{pid}/picture.png")
    assert picture.status_code == 200 and picture.content.startswith(b"\x89PNG")
    assert client.get(f"/v1/parts/{pid}/picture.png").content == picture.content  # kept: made once
    assert_problem(client.get(f"/v1/parts/{pid}/model.stl", params={"tolerance": 0}), 422)
    assert client.delete(f"/v1/parts/{pid}").status_code == 204
    assert_problem(client.get(f"/v1/parts/{pid}"), 404)
    assert_problem(client.delete(f"/v1/parts/{pid}"), 404)


def test_a_part_from_the_web_form_is_its_file(client):
    data = step_of(torus_ring(), "INCH")
    r = client.post("/v1/parts", files={"file": ("ring.stp", data, "application/step")})
    assert r.status_code == 201, r.text
    part = r.json()
    assert (part["name"], part["unit"], part["faces_by_kind"]) == ("ring.stp", "inch",
                                                                    {"cone": 1, "plane": 8, "torus": 2})  # fmt: skip
    assert part["box"][3] == pytest.approx(60.0, abs=1e-6)  # in mm
    client.delete(f"/v1/parts/{part['id']}")


@pytest.mark.parametrize(
    "body, status, says",
    [
        (b"G21 G90\nG1 X0 Y0 Z0\n", 422, "not a STEP file"),
        (b"ISO-10303-21;\nHEADER;\n", 422, "truncated"),
        (b"", 422, "not a STEP file"),
    ],
    ids=["gcode", "truncated", "empty"],
)
def test_a_file_that_is_not_a_part_is_a_422_and_nothing_is_kept(client, server, body, status, says):
    before = {p["id"] for p in client.get("/v1/parts").json()["items"]}
    r = client.post("/v1/parts", content=body, headers={"content-type": "application/step"})
    assert says in assert_problem(r, status)["detail"]
    assert {p["id"] for p in client.get("/v1/parts").json()["items"]} == before
    assert not [f for f in (server.data_dir / "models").glob(".new-*")]  # no stage left


def test_a_part_over_the_upload_limit_is_a_413_and_another_type_a_415(client):
    r = client.post("/v1/parts", content=b"x", headers={"content-type": "image/png"})
    assert_problem(r, 415)
    r = httpx.post(client.base_url.join("/v1/parts"), content=b"ISO-10303-21;" + b" " * (80 << 20),
                   headers={"content-type": "application/step"}, timeout=120)  # fmt: skip
    assert assert_problem(r, 413)["limit"] == "max_upload_bytes"


def test_the_command_line_adds_lists_shows_and_deletes_parts(tmp_path, plate_step):
    f = tmp_path / "plate.step"
    f.write_bytes(plate_step)
    data = tmp_path / "data"
    added = millcert("part", "add", f, data=data)
    assert added.returncode == 0, added.stderr
    pid = added.stdout.split()[1]
    assert "unit millimetre" in added.stdout and "19 faces: cylinder 6, plane 12, sphere 1" in added.stdout
    assert "added before" in millcert("part", "add", f, data=data).stdout
    assert pid in millcert("part", "list", data=data).stdout
    assert '"faces": 19' in millcert("part", "show", pid, data=data).stdout
    bad = tmp_path / "bad.step"
    bad.write_bytes(b"G1 X0\n")
    refused = millcert("part", "add", bad, data=data)
    assert refused.returncode == 2 and "not a STEP file" in refused.stderr
    missing = millcert("part", "add", tmp_path / "nowhere.step", data=data)
    assert missing.returncode == 2 and "nowhere.step" in missing.stderr
    assert millcert("part", "delete", pid, data=data).returncode == 0
    assert millcert("part", "show", pid, data=data).returncode == 2


def test_a_damaged_part_is_410_and_the_list_still_answers(client, server):
    data = step_of(plate(), "INCH")  # a part of its own (not the module's plate)
    pid = client.post("/v1/parts", content=data, headers={"content-type": "application/step"}).json()["id"]
    folder = server.data_dir / "models" / pid
    model = (folder / "model.step").read_bytes()
    (folder / "model.step").write_bytes(model[:200] + bytes([model[200] ^ 1]) + model[201:])  # a flipped bit
    assert "damaged" in assert_problem(client.get(f"/v1/parts/{pid}/model.step"), 410)["detail"]
    (folder / "state.json").write_bytes((folder / "state.json").read_bytes()[:40])  # truncated
    assert_problem(client.get(f"/v1/parts/{pid}"), 410)
    listing = client.get("/v1/parts")
    assert listing.status_code == 200 and pid not in {p["id"] for p in listing.json()["items"]}


@pytest.fixture(scope="module")
def named_part(tmp_path_factory):
    """The B-spline-topped block with its top face named `top:surface` (the rest unnamed), as a
    file, and its drop-cutter finishing program for a ball of R 3 (and the same 0.05 lower)."""
    from cad.occ import faces, surface_kind
    from service.check.certify import customer_model
    from service.geometry.nominal import customer_nominal

    block = free_form()
    top = next(k for k, face in enumerate(faces(block.val().wrapped)) if surface_kind(face) == "bspline")
    f = tmp_path_factory.mktemp("named") / "block.step"
    f.write_bytes(labelled_step(block, {top: "top:surface"}))
    model = customer_model(f)
    pts = drop_path(customer_nominal(model.file, model.doc["sha256"]), 3.0)
    return f, pts, gcode_of(pts), gcode_of(pts - [0.0, 0.0, 0.05])


def test_a_program_is_checked_against_a_customers_part(client, named_part):
    """POST /v1/reports?part=<id>: the report is against the part's own faces and features,
    and says which part; the same program 0.05 lower fails with its gouges on the named top."""
    f, pts, program, lower = named_part
    pid = client.post("/v1/parts", content=f.read_bytes(), params={"name": "block.step"},
                      headers={"content-type": "application/step"}).json()["id"]  # fmt: skip
    part = client.get(f"/v1/parts/{pid}").json()
    assert {x["id"]: x["faces"] for x in part["features"]} == {"top": 1, "part": 5}
    params = {"part": pid, "tool_radius": 3, "grid_step": 0.5}
    r = client.post("/v1/reports", params=params, content=program)
    assert r.status_code == 201, r.text
    rep = r.json()
    assert rep["parameters"]["part"]["id"] == pid and rep["parameters"]["part"]["name"] == "block.step"
    assert rep["summary"]["gouge"] == 0 and rep["summary"]["min"] > -1e-3
    assert {x["feature"] for x in rep["features"]} == {"top", "part"}
    assert {x["face"]: x["kind"] for x in rep["faces"]}["top:surface"] == "bspline"
    low = client.post("/v1/reports", params=params, content=lower).json()
    assert low["verdict"] == "not_certified" and "top" in low["failing"]["features"]
    assert low["summary"]["largest_gouge"] == pytest.approx(0.05, abs=2e-3)
    csv = client.get(f"/v1/reports/{low['id']}/points.csv")
    assert csv.status_code == 200 and ",top:surface," in csv.text
    # a program zero elsewhere: the same program written from it, the same deviations
    moved = client.post("/v1/reports", params={**params, "origin": "10,5,-2"}, content=gcode_of(pts - [10, 5, -2]))
    assert moved.status_code == 201, moved.text
    assert moved.json()["summary"]["max"] == pytest.approx(rep["summary"]["max"], abs=1e-9)
    assert moved.json()["parameters"]["part"]["origin"] == [10.0, 5.0, -2.0]


def test_a_check_against_a_part_it_cannot_have_is_refused(client, named_part):
    f, _, program, _ = named_part
    pid = client.post("/v1/parts", content=f.read_bytes(), headers={"content-type": "application/step"}).json()["id"]
    assert "no part" in assert_problem(client.post("/v1/reports", params={"part": "f" * 32, "tool_radius": 3},
                                                   content=program), 404)["detail"]  # fmt: skip
    bad = client.post("/v1/reports", params={"part": pid, "tool_radius": 3, "features": "dome"}, content=program)
    assert "unknown feature 'dome': one of" in assert_problem(bad, 422)["detail"]
    bad = client.post("/v1/reports", params={"tool_radius": 3, "origin": "1,2,3"}, content=program)
    assert "origin" in assert_problem(bad, 422)["detail"]
    bad = client.post("/v1/reports", params={"part": pid, "tool_radius": 3, "origin": "1,2"}, content=program)
    assert "three numbers" in assert_problem(bad, 422)["detail"]
    rid = client.post("/v1/reports", params={"part": pid, "tool_radius": 3}, content=program).json()["id"]
    plan = client.post(f"/v1/reports/{rid}/probe-plans")
    assert "test part's reports only" in assert_problem(plan, 422)["detail"]


def test_the_command_line_checks_against_a_step_file_or_a_kept_part(tmp_path, named_part):
    f, _, program, lower = named_part
    nc = tmp_path / "finish.nc"
    nc.write_bytes(lower)
    run = millcert("check", "--part", f, "--tool-radius", "3", "--out", tmp_path / "out", nc, data=tmp_path / "d")
    assert run.returncode == 1, run.stderr  # not certified: the gouges
    assert "fails: top" in run.stdout, run.stdout
    pid = millcert("part", "add", f, data=tmp_path / "d").stdout.split()[1]
    nc.write_bytes(program)
    kept = millcert("check", "--part", pid, "--tool-radius", "3", "--out", tmp_path / "o2", nc, data=tmp_path / "d")
    assert kept.returncode in (0, 1), kept.stderr
    assert json.loads((tmp_path / "o2" / "report.json").read_text())["parameters"]["part"]["id"] == pid
    nowhere = millcert("check", "--part", tmp_path / "nowhere.step", "--tool-radius", "3", nc, data=tmp_path / "d")
    assert nowhere.returncode == 2 and "neither a STEP file nor" in nowhere.stderr


def test_a_reference_toolpath_on_a_customers_part_checks_clean_against_it(client, named_part):
    """Technique a on the part itself (POST /v1/toolpaths with part=<id>): a drop-cutter
    finishing path on its exact faces, kept by the part's bytes, which checks without a gouge."""
    f, _, _, _ = named_part
    pid = client.post("/v1/parts", content=f.read_bytes(), headers={"content-type": "application/step"}).json()["id"]
    body = {"technique": "a", "tool_radius": 3, "scallop": 0.05, "format": "gcode", "part": pid}
    r = client.post("/v1/toolpaths", json=body, timeout=240)
    assert r.status_code == 200, r.text
    assert int(r.headers["x-millcert-cl-points"]) > 1000
    again = client.post("/v1/toolpaths", json=body)
    assert again.content == r.content  # kept
    rep = client.post("/v1/reports", params={"part": pid, "tool_radius": 3}, content=r.content).json()
    assert rep["summary"]["gouge"] == 0 and rep["summary"]["in_band"] > 0.5 * rep["summary"]["evaluated"]
    assert "no part" in assert_problem(client.post("/v1/toolpaths", json={**body, "part": "e" * 32}), 404)["detail"]
    bad = client.post("/v1/toolpaths", json={**body, "part_tool_radius": 5})
    assert "part_tool_radius" in assert_problem(bad, 422)["detail"]
