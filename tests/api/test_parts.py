"""Customer parts over HTTP against a real server: a STEP file sent as the raw body or from a
form, described by a worker (unit, box, faces by kind, validity), kept, listed, downloaded as
sent, deleted; the same file twice is the same part; a file that is not one part is a 4xx
saying why, and nothing is kept of it. The command line's `millcert part` on the same store."""

import httpx
import pytest

from tests.helpers.cli import millcert
from tests.helpers.http import assert_problem
from tests.helpers.parts import plate, step_of, torus_ring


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
