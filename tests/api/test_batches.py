"""Batches for CI gates over real HTTP: a zip or a multipart form of toolpaths, one report each,
the summary table, JUnit XML read back by a parser; refused files as error cases; a worker
killed in the middle of a batch; the CLI's --junit."""

import csv
import io
import os
import signal
import time
import xml.etree.ElementTree as ET
import zipfile

import pytest

from api.cli import main
from api.schemas import BatchOut
from tests.helpers.http import assert_problem, flat_zigzag_gcode

PARAMS = {"tool_radius": 5, "grid_step": 0.5, "region": "4,3,10,5"}
BROKEN = b"G21 G90\nG0 X0 Y0 Z5\nG1 X1 Y F100\n"  # line 3: Y without a value


def zipped(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in files.items():
            z.writestr(name, data)
        z.writestr("notes/", b"")  # a folder: not a toolpath
    return buf.getvalue()


def wait_batch(client, location: str, timeout: float = 300) -> dict:
    t0 = time.time()
    while time.time() - t0 < timeout:
        body = client.get(location).json()
        if body["status"] == "done":
            return body
        time.sleep(0.3)
    raise AssertionError("the batch did not end")


def suites(xml_text: str) -> dict[str, ET.Element]:
    root = ET.fromstring(xml_text)
    assert root.tag == "testsuites"
    return {s.get("name"): s for s in root.findall("testsuite")}


def test_a_zip_batch_gives_a_report_each_a_summary_and_junit(client, server):
    files = {"good.nc": flat_zigzag_gcode(), "posts/gouge.nc": flat_zigzag_gcode(z=-0.3), "broken.nc": BROKEN}
    r = client.post(
        "/v1/batches",
        params={**PARAMS, "name": "build 42"},
        content=zipped(files),
        headers={"content-type": "application/zip"},
    )
    assert r.status_code == 202, r.text
    assert r.headers["location"] == f"/v1/batches/{r.json()['id']}"
    batch = wait_batch(client, r.headers["location"])
    BatchOut.model_validate(batch)
    items = {it["name"]: it for it in batch["items"]}
    assert list(items) == ["good.nc", "posts/gouge.nc", "broken.nc"]  # the archive's order, folders left out
    assert items["good.nc"]["verdict"] == "certified" and items["good.nc"]["status"] == "done"
    assert items["posts/gouge.nc"]["verdict"] == "not_certified"
    assert items["posts/gouge.nc"]["failing_features"] == ["block"]
    assert items["posts/gouge.nc"]["largest_gouge_mm"] == pytest.approx(0.3, abs=1e-6)
    assert items["broken.nc"]["status"] == "refused" and "line 3" in items["broken.nc"]["problem"]
    assert items["broken.nc"]["report"] is None
    assert batch["verdict"] == "not_certified" and batch["counts"] == {"done": 2, "refused": 1}
    assert batch["name"] == "build 42" and batch["parameters"]["region"] == "4,3,10,5"
    # each report is a report of its own, with the file's name
    rep = client.get(items["good.nc"]["report"]).json()
    assert rep["verdict"] == "certified" and rep["filename"] == "good.nc"

    junit = client.get(batch["links"]["junit"])
    assert junit.status_code == 200 and junit.headers["content-type"].startswith("application/xml")
    s = suites(junit.text)
    assert set(s) == set(files)
    good, gouge, broken = s["good.nc"], s["posts/gouge.nc"], s["broken.nc"]
    assert (good.get("failures"), good.get("errors")) == ("0", "0")
    block = next(c for c in gouge.findall("testcase") if c.get("name") == "block")
    failure = block.find("failure")
    assert failure is not None and failure.get("type") == "gouge" and "toolpath line" in failure.text
    assert gouge.get("failures") == "1"
    # a feature outside the region is skipped, not passed: no evidence
    groove = next(c for c in good.findall("testcase") if c.get("name") == "groove.small")
    assert groove.find("skipped") is not None
    (case,) = broken.findall("testcase")
    assert case.find("error") is not None and "line 3" in case.find("error").text
    root = ET.fromstring(junit.text)
    assert int(root.get("errors")) == 1 and int(root.get("failures")) == 1
    assert int(root.get("tests")) == sum(int(x.get("tests")) for x in s.values())

    table = list(csv.DictReader(io.StringIO(client.get(batch["links"]["summary"]).text)))
    assert [row["name"] for row in table] == list(files)
    assert table[1]["failing_features"] == "block" and table[2]["status"] == "refused"
    assert batch["id"] in {b["id"] for b in client.get("/v1/batches").json()["items"]}
    # the table's rows are kept with the reports' records: the batch's view reads no report.json
    # (a damaged one shows when a report itself, or the JUnit file, is read)
    gouge_id = items["posts/gouge.nc"]["report"].rsplit("/", 1)[1]
    (server.data_dir / "reports" / gouge_id / "report.json").write_text("{}")
    assert client.get(r.headers["location"]).json()["items"] == batch["items"]
    assert_problem(client.get(batch["links"]["junit"]), 410)

    # deleting the batch deletes its reports
    assert client.delete(r.headers["location"]).status_code == 204
    assert client.get(r.headers["location"]).status_code == 404
    assert client.get(items["good.nc"]["report"]).status_code == 404


def test_one_report_is_a_junit_suite_of_its_own(client):
    """The JUnit of one report: a suite named for the file, a case per feature, the gouge a
    failure with its toolpath line, a feature outside the region skipped, the report linked."""
    named = {"content-disposition": 'attachment; filename="posts/post-v2.nc"'}  # RFC 6266: a label, its last segment
    r = client.post("/v1/reports", params=PARAMS, content=flat_zigzag_gcode(z=-0.3), headers=named)
    assert r.status_code == 201, r.text
    rep = r.json()
    assert rep["filename"] == "post-v2.nc"
    junit = client.get(rep["links"]["junit"])
    assert junit.status_code == 200 and junit.headers["content-type"].startswith("application/xml")
    assert rep["id"] in junit.headers["content-disposition"]
    root = ET.fromstring(junit.text)
    (suite,) = root.findall("testsuite")
    assert suite.get("name") == rep["filename"]
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert set(cases) == {f["feature"] for f in rep["features"]} | {"tool assembly", "rapid moves"}
    failure = cases["block"].find("failure")
    assert failure is not None and failure.get("type") == "gouge" and "toolpath line" in failure.text
    assert cases["groove.small"].find("skipped") is not None
    props = {p.get("name"): p.get("value") for p in suite.iter("property")}
    assert props["report"] == f"/v1/reports/{rep['id']}" and props["verdict"] == "not_certified"
    assert root.get("failures") == "1" and root.get("errors") == "0"
    assert_problem(client.get("/v1/reports/" + "0" * 32 + "/junit.xml"), 404)


def test_a_multipart_batch_takes_its_parameters_from_fields(client):
    r = client.post(
        "/v1/batches",
        files=[("file", ("a.nc", flat_zigzag_gcode())), ("file", ("b.nc", flat_zigzag_gcode(z=-0.3)))],
        data={"tool_radius": "5", "grid_step": "0.5", "region": "4,3,10,5", "name": "form"},
    )
    assert r.status_code == 202, r.text
    batch = wait_batch(client, r.headers["location"])
    assert [it["verdict"] for it in batch["items"]] == ["certified", "not_certified"]
    assert batch["name"] == "form"
    # a bad shared parameter is the same 422 as for one report
    bad = client.post("/v1/batches", files=[("file", ("a.nc", b"G0 X0"))], data={"grid_step": "-1"})
    assert_problem(bad, 422)


@pytest.mark.parametrize(
    "body, ctype, status, what",
    [
        (b"not a zip", "application/zip", 422, "not a zip"),
        (zipped({}), "application/zip", 422, "no toolpath"),
        (b"G0 X0 Y0 Z0\n", "text/plain", 415, "zip archive"),
    ],
)
def test_what_a_batch_refuses(client, body, ctype, status, what):
    r = client.post("/v1/batches", params=PARAMS, content=body, headers={"content-type": ctype})
    assert what in assert_problem(r, status)["detail"]


def test_junit_waits_for_the_batch_and_too_many_files_are_refused(tmp_path, servers):
    data = tmp_path / "data"
    data.mkdir()
    with servers.new(data, workers=1, max_batch_files=2) as s:
        with s.client() as c:
            three = zipped({f"{k}.nc": flat_zigzag_gcode() for k in range(3)})
            r = c.post("/v1/batches", params=PARAMS, content=three, headers={"content-type": "application/zip"})
            assert "more than 2" in assert_problem(r, 422)["detail"]
            slow = zipped({"fine.nc": flat_zigzag_gcode(), "b.nc": flat_zigzag_gcode()})
            r = c.post(
                "/v1/batches",
                params={**PARAMS, "grid_step": 0.05},
                content=slow,
                headers={"content-type": "application/zip"},
            )
            assert r.status_code == 202
            early = c.get(r.json()["links"]["junit"])
            assert "still running" in assert_problem(early, 409)["detail"]


@pytest.mark.slow
def test_a_worker_killed_in_a_batch_fails_that_check_and_the_batch_goes_on(tmp_path, servers):
    data = tmp_path / "data"
    data.mkdir()
    with servers.new(data, workers=1) as s:
        with s.client() as c:
            # the first check is long (a fine grid over the whole part); the others are quick
            files = {"long.nc": flat_zigzag_gcode(), "b.nc": flat_zigzag_gcode(), "c.nc": flat_zigzag_gcode()}
            r = c.post(
                "/v1/batches",
                params={"tool_radius": 5, "grid_step": 0.1},
                content=zipped(files),
                headers={"content-type": "application/zip"},
            )
            assert r.status_code == 202
            first = r.json()["items"][0]["report"]
            t0 = time.time()
            while c.get(first).json()["status"] != "running":
                assert time.time() - t0 < 120
                time.sleep(0.2)
            for pid in s.children():
                os.kill(pid, signal.SIGKILL)
            batch = wait_batch(c, r.headers["location"], timeout=400)
            statuses = [it["status"] for it in batch["items"]]
            assert statuses == ["failed", "done", "done"], batch
            assert "died" in c.get(first).json()["error"]["detail"]
            s_ = suites(c.get(batch["links"]["junit"]).text)
            assert s_["long.nc"].find("testcase/error") is not None


def test_the_cli_checks_several_files_and_writes_junit(tmp_path, capsys):
    good, gouge, broken = tmp_path / "good.nc", tmp_path / "gouge.nc", tmp_path / "broken.nc"
    good.write_bytes(flat_zigzag_gcode())
    gouge.write_bytes(flat_zigzag_gcode(z=-0.3))
    broken.write_bytes(BROKEN)
    junit = tmp_path / "junit.xml"
    args = ["check", str(good), str(gouge), "--out", str(tmp_path / "out"), "--junit", str(junit)]
    args += ["--tool-radius", "5", "--grid-step", "0.5", "--region", "4,3,10,5"]
    assert main(args) == 1  # one not certified
    assert (tmp_path / "out" / "good" / "report.json").exists()
    assert (tmp_path / "out" / "gouge" / "report.json").exists()
    s = suites(junit.read_text())
    assert s["good.nc"].get("failures") == "0" and s["gouge.nc"].get("failures") == "1"
    assert main([*args[:3], str(broken), *args[3:]]) == 2  # a file the reader refuses: an error
    s = suites(junit.read_text())
    assert s["broken.nc"].find("testcase/error") is not None
    assert "broken.nc:3:" in capsys.readouterr().err
