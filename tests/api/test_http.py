"""The service over real HTTP (uvicorn started by the test): every endpoint, bad inputs as
problem+json, 201/202, progress, restart, a killed worker."""

import csv
import io
import json
import os
import signal
import time

import pytest
import trimesh

from api.schemas import JobOut, ReportList, ReportOut
from tests.helpers.http import assert_problem, flat_zigzag_gcode
from tests.helpers.server import csrf_of, wait_done


def test_health_and_readiness(client):
    assert client.get("/healthz").json()["status"] == "ok"
    r = client.get("/readyz")
    assert r.status_code == 200 and r.json()["workers"] >= 1


def test_testpart_description(client):
    body = client.get("/v1/testpart", params={"tool_radius": 5}).json()
    assert body["parameters"]["tool_radius"] == 5
    assert body["bounding_box"]["min"][:2] == pytest.approx([0, 0], abs=1e-6)
    ids = {f["id"] for f in body["features"]}
    assert {"groove.small", "normal.butterfly", "normal.tetrahedron", "undercut", "smooth"} <= ids
    face = next(f for f in body["faces"] if f["id"] == "normal.blend:cap")
    assert face["kind"] == "sphere" and face["area"] > 0 and len(face["normal"]) == 3


def test_step_download_reimports_with_names(client, tmp_path):
    r = client.get("/v1/testpart/model.step", params={"tool_radius": 5})
    assert r.status_code == 200 and r.headers["content-type"].startswith("model/step")
    assert 'filename="millcert-testpart-R5.step"' in r.headers["content-disposition"]
    p = tmp_path / "m.step"
    p.write_bytes(r.content)
    from cad import occ
    from cad.export import read_step

    imp = read_step(p)
    assert occ.is_valid(imp.shape) and len(imp.face_names) == len(occ.faces(imp.shape)) > 100
    r = client.get("/v1/testpart/surfaces.step", params={"tool_radius": 5})
    assert r.status_code == 200 and b"OPEN_SHELL" in r.content


def test_stl_download_is_watertight(client):
    r = client.get("/v1/testpart/model.stl", params={"tool_radius": 5, "tolerance": 0.05, "angle": 10})
    assert r.status_code == 200 and r.headers["content-type"].startswith("model/stl")
    mesh = trimesh.load(io.BytesIO(r.content), file_type="stl")
    assert mesh.is_watertight


@pytest.mark.parametrize(
    "path, params",
    [
        ("/v1/testpart", {"tool_radius": 0}),
        ("/v1/testpart", {"tool_radius": -1}),
        ("/v1/testpart", {"tool_radius": "abc"}),
        ("/v1/testpart/model.step", {"tool_radius": 7}),
        ("/v1/testpart/model.stl", {"tolerance": 0}),
        ("/v1/testpart/model.stl", {"angle": 200}),
        ("/v1/reports", {"limit": 0}),
    ],
)
def test_bad_parameters_are_422_problems(client, path, params):
    body = assert_problem(client.get(path, params=params), 422)
    assert body["detail"]


def test_a_post_answers_at_once_unless_the_client_prefers_to_wait(client):
    """RFC 7240: without Prefer (or with respond-async) the answer is 202 and the job to follow,
    whatever its size; with wait=N a small job is answered 201 with its report, and the
    preference applied is named."""
    post = dict(params={"tool_radius": 5, "grid_step": 1}, content=flat_zigzag_gcode())
    for prefer in (None, "respond-async", "wait=0", "handling=lenient", "wait=soon"):
        r = client.post("/v1/reports", **post, headers={"Prefer": prefer} if prefer else {"Prefer": ""})
        assert r.status_code == 202, (prefer, r.text)
        job = JobOut.model_validate(r.json())
        assert r.headers["location"] == job.links.self and job.links.events.endswith("/events")
        assert "Prefer" in r.headers["vary"]
        applied = r.headers.get("preference-applied")
        assert applied == ("respond-async" if prefer in ("respond-async", "wait=0") else None), (prefer, applied)
        assert wait_done(client, r.headers["location"])["status"] == "done"
    r = client.post("/v1/reports", **post, headers={"Prefer": "respond-async, wait=30"})
    assert r.status_code == 201 and r.json()["status"] == "done", r.text
    assert r.headers["preference-applied"] == "wait=30"
    r = client.post("/v1/reports", **post, headers={"Prefer": "wait=100000"})  # capped by the sync timeout
    assert r.status_code == 201 and r.headers["preference-applied"] == "wait=120", r.headers


def test_small_job_answers_201_with_the_report(client):
    r = client.post(
        "/v1/reports",
        params={"tool_radius": 5, "grid_step": 1},
        content=flat_zigzag_gcode(),
        headers={"content-type": "application/octet-stream"},
    )
    assert r.status_code == 201, r.text
    rep = r.json()
    assert r.headers["location"] == f"/v1/reports/{rep['id']}"
    for key in (
        "id",
        "status",
        "progress",
        "error",
        "verdict",
        "band",
        "parameters",
        "software",
        "summary",
        "features",
        "faces",
    ):
        assert key in rep
    assert rep["status"] == "done" and rep["progress"] == 1.0 and rep["error"] is None
    assert rep["band"] == {"lower": -0.01, "upper": 0.02, "source": "cam"}
    assert rep["software"]["version"]
    for key in (
        "evaluated",
        "in_band",
        "excess",
        "gouge",
        "unreachable",
        "uncut",
        "not_checkable",
        "min",
        "max",
        "mean",
        "rms",
    ):
        assert key in rep["summary"]
    feat = {f["feature"]: f for f in rep["features"]}
    assert feat["block"]["evaluated"] > 0 and feat["block"]["in_band"] > 0  # the rim of the path is excess
    for key in ("evaluated", "in_band", "excess", "gouge", "unreachable", "min", "max", "rms", "verdict"):
        assert key in feat["block"]
    assert {"face", "feature"} <= set(rep["faces"][0])
    # GET gives the same report; the files are there
    again = client.get(f"/v1/reports/{rep['id']}").json()
    assert again["summary"] == rep["summary"]
    r = client.get(f"/v1/reports/{rep['id']}/points.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert {"x", "y", "z_machined", "z_nominal", "deviation", "face", "feature", "status"} <= set(rows[0])
    assert {row["status"] for row in rows} <= {"in_band", "excess", "gouge", "unreachable", "uncut", "not_checkable"}
    assert sum(row["status"] == "in_band" for row in rows) == rep["summary"]["in_band"]
    # the same points in Parquet, at full precision
    import pyarrow.parquet as pq

    r = client.get(rep["links"]["points_parquet"])
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/vnd.apache.parquet")
    table = pq.read_table(io.BytesIO(r.content)).to_pydict()
    assert len(table["x"]) == len(rows) and table["status"] == [row["status"] for row in rows]
    assert [round(x, 6) for x in table["x"]] == [float(row["x"]) for row in rows]
    assert [e is None for e in table["deviation"]] == [row["deviation"] == "" for row in rows]
    assert all(
        e is None or abs(e - float(row["deviation"])) <= 5e-10 for e, row in zip(table["deviation"], rows, strict=True)
    )
    assert table["face"] == [row["face"] or None for row in rows]
    for name in ("map", "render", "render_features"):
        r = client.get(rep["links"][name])
        assert r.status_code == 200 and r.content[:8] == b"\x89PNG\r\n\x1a\n", name
    r = client.get(f"/v1/reports/{rep['id']}/report.html")
    assert r.status_code == 200 and "certified" in r.text
    listed = client.get("/v1/reports").json()
    assert any(item["id"] == rep["id"] for item in listed["items"])
    # the report and the list match their documented schemas, field for field
    ReportOut.model_validate(rep)
    ReportList.model_validate(listed)


def test_multipart_upload_like_the_web_form(client):
    r = client.post(
        "/v1/reports",
        files={"file": ("../../etc/passwd.nc", flat_zigzag_gcode())},
        data={"tool_radius": "5", "grid_step": "1", "chordal": "0.02"},
    )
    assert r.status_code == 201, r.text
    rep = r.json()
    assert rep["band"]["lower"] == -0.02
    rec = client.get(f"/v1/reports/{rep['id']}").json()
    assert rec["filename"] == "passwd.nc"  # a label only, never a path


def test_large_job_answers_202_and_can_be_followed(client):
    r = client.post("/v1/reports", params={"tool_radius": 5, "grid_step": 0.2}, content=flat_zigzag_gcode())
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["status"] in ("queued", "running") and 0 <= job["progress"] <= 1
    JobOut.model_validate(job)
    # server-sent events until the end
    seen = []
    with client.stream("GET", f"/v1/reports/{job['id']}/events") as s:
        assert s.headers["content-type"].startswith("text/event-stream")
        for line in s.iter_lines():
            if line.startswith("event:"):
                seen.append(line.split(":", 1)[1].strip())
            if seen and seen[-1] in ("done", "failed"):
                break
    assert seen[-1] == "done" and "progress" in seen
    rep = wait_done(client, r.headers["location"])
    assert rep["status"] == "done" and rep["verdict"] in ("certified", "not_certified")
    assert rep["summary"]["uncut"] > 0


GOOD = "G21 G90\nG0 X1 Y1 Z5\nG1 Z0 F100\nX10\n"


@pytest.mark.parametrize(
    "body, params, code",
    [
        (b"G21\nG0 X0 Y0 Z5\nG41 X1\n", {"tool_radius": 5}, "compensation-entry"),  # 1 mm, not > R 5
        (b"G0 X0 Y0 Z5\nG1 X1\n", {"tool_radius": 5}, "units-missing"),
        (b"G21\nG0 X0 Y0 Z5\nG55 G1 X1 F100\n", {"tool_radius": 5}, "work-offset"),
        (b"G21\nG0 X0 Y0 Z5\nG87 X1 Y1 Z-1 R2\n", {"tool_radius": 5}, "canned-cycle"),
        (b"G21\nG0 X0 Y0 Z5 A1\n", {"tool_radius": 5}, "rotary-axis"),
        (b"G21\nG0 X0 Y0 Z5\nG1 X#1 F100\n", {"tool_radius": 5}, "variable-undefined"),
        (b"G21\nG0 X0 Y0 Z5 (open\n", {"tool_radius": 5}, "unclosed-comment"),
        (b"G21\nG0 X0 Y0 Z5\x00\n", {"tool_radius": 5}, "nul-byte"),
        (b"G21\nG0 X0 Y0 Z5 (\xff)\n", {"tool_radius": 5}, "encoding"),
        (b"UNITS/MM\nGOTO/1,2,3\n", {}, "apt-tool-missing"),
        (b"UNITS/MM\nCUTTER/10\nGOTO/1,2,3,0,1,0\n", {}, "apt-tool-axis"),
        (b'{"units": "mm", "points": [[0,0,0]]}', {"tool_radius": 5}, "reference-missing"),
        (b"x,y,z\n0,0,abc\n", {"tool_radius": 5, "units": "mm", "reference": "tip"}, "bad-number"),
        (b"", {"tool_radius": 5}, "empty"),
        (b"hello world\n", {"tool_radius": 5}, "format-unknown"),
    ],
)
def test_bad_toolpaths_are_422_with_line_and_column(client, body, params, code):
    r = client.post("/v1/reports", params={"grid_step": 2, **params}, content=body)
    problem = assert_problem(r, 422)
    assert problem["errors"][0]["code"] == code
    assert problem["errors"][0]["line"] >= 1 and problem["errors"][0]["column"] >= 1
    # the parameter that fixes it, where one does (the page marks its field, the CLI names its flag)
    fixed_by = {"units-missing": "units", "work-offset": "work_offsets", "apt-tool-missing": "tool_radius",
                "reference-missing": "reference", "format-unknown": "format"}  # fmt: skip
    assert problem["errors"][0].get("parameter") == fixed_by.get(code)


@pytest.mark.parametrize(
    "params, parameter",
    [
        ({"grid_step": 2}, "tool_radius"),
        ({"tool_radius": 5, "grid_step": 0}, "grid_step"),
        ({"tool_radius": -5}, "tool_radius"),
        ({"tool_radius": 5, "format": "step"}, "format"),
        ({"tool_radius": 5, "units": "furlong"}, "units"),
        ({"tool_radius": 5, "lower": -0.1}, "upper"),
        ({"tool_radius": 5, "chordal": 0.01, "iso_t": 0.05}, "band"),
        ({"tool_radius": 8}, "part_tool_radius"),
        ({"tool_radius": 5, "grid_step": 0.01}, "max_grid_points"),
        ({"tool_radius": 5, "bogus": 1}, "bogus"),
    ],
)
def test_bad_parameters_of_a_check(client, params, parameter):
    r = client.post("/v1/reports", params=params, content=GOOD.encode())
    body = assert_problem(r, 422)
    text = json.dumps(body)
    assert parameter in text


def test_body_over_the_limit_is_413(client):
    r = client.post("/v1/reports", params={"tool_radius": 5}, content=b"G21\n" + b"G0 X0 Y0 Z5\n" * 200_000)
    body = assert_problem(r, 413)
    assert "limit" in body["detail"]


def test_reference_toolpaths_download_and_read_back(client, server):
    from cad.layout import layout
    from service.toolpath.formats.apt import read_apt
    from service.toolpath.formats.gcode import read_gcode

    x0, y0, x1, y1 = layout(5.0)["normal.blend"]
    body = {"technique": "b", "format": "apt", "window": [x0, y0, x1, y1]}
    r = client.post("/v1/toolpaths", json=body, timeout=300)
    assert r.status_code == 200, r.text
    assert r.headers["content-disposition"] == 'attachment; filename="millcert-technique-b-R5.aptsource"'
    n = int(r.headers["x-millcert-cl-points"])
    path = read_apt(r.text, units="mm")
    assert len(path) == n > 1000 and path.tool_radius == 5.0

    def kept():  # the cached file of this request (other tests share the server's folder)
        return {
            f: f.stat().st_mtime_ns
            for f in (server.data_dir / "toolpaths").glob("*.aptsource")
            if f.read_bytes() == r.content
        }

    first = kept()
    assert len(first) == 1
    again = client.post("/v1/toolpaths", json=body)
    assert again.content == r.content  # the same file, kept: not generated (nor written) twice
    assert kept() == first
    r = client.post(
        "/v1/toolpaths", json={"technique": "a", "window": [x0, y0, x1, y1], "reference": "center"}, timeout=300
    )
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/x-gcode")
    g = read_gcode(r.text, units="mm", reference="center")
    # the CL points, and the machine-ready program's approach (3 moves) and retract (1)
    assert len(g) == int(r.headers["x-millcert-cl-points"]) + 4 and g.points[:, 2].min() > 0
    assert "T1 M6" in r.text and "S10000 M3" in r.text and r.text.rstrip().endswith("M30\n%")


@pytest.mark.parametrize(
    "body, field",
    [
        ({"technique": "c"}, "technique"),
        ({"scallop": 7}, "scallop"),
        ({"tool_radius": 0.2}, "tool_radius"),
        ({"window": [50, 50, 10, 10]}, "window"),
        ({"window": [500, 500, 510, 510], "technique": "b"}, "window"),
        ({"window": [500, 500, 510, 510]}, "window"),
        ({"format": "stl"}, "format"),
        ({"extra": 1}, "extra"),
        ({"scallop": 0.0001, "tool_radius": 1}, "scallop"),  # 28 um step-over: over MAX_PASSES passes
        ({"step_over": 0.01}, "step_over"),
        ({"technique": "b", "scallop": 0.0001, "chordal": 0.0001}, "scallop"),
        ({"part_tool_radius": True, "window": [60, 60, 70, 70]}, "part_tool_radius"),  # JSON's true is no number
    ],
)
def test_bad_toolpath_requests_are_422(client, body, field):
    r = client.post("/v1/toolpaths", json=body, timeout=120)
    p = assert_problem(r, 422)
    assert field in json.dumps(p)


def test_a_body_that_is_not_utf8_is_422(client):
    r = client.post("/v1/toolpaths", content=b"\xff\xfe{", headers={"content-type": "application/json"})
    p = assert_problem(r, 422)
    assert p["errors"][0]["location"] == ["body"]


def test_a_reference_path_checks_in_band_where_it_machines(client):
    """Technique a over the dome and its surroundings, checked by the service: the dome's
    feature is certified (the block top outside the window is left uncut)."""
    from cad.layout import layout

    x0, y0, x1, y1 = layout(5.0)["normal.blend"]
    r = client.post(
        "/v1/toolpaths", json={"technique": "a", "window": [x0 - 10, y0 - 10, x1 + 10, y1 + 10]}, timeout=300
    )
    assert r.status_code == 200
    rep = client.post(
        "/v1/reports", content=r.content, params={"tool_radius": 5, "grid_step": 0.5, "units": "mm"}, timeout=300
    )
    assert rep.status_code in (201, 202), rep.text
    report = rep.json() if rep.status_code == 201 else wait_done(client, rep.headers["location"])
    blend = next(f for f in report["features"] if f["feature"] == "normal.blend")
    assert blend["verdict"] == "certified" and blend["evaluated"] > 1000


def test_unknown_report_is_404(client):
    assert_problem(client.get("/v1/reports/" + "0" * 32), 404)
    assert_problem(client.get("/v1/reports/" + "0" * 32 + "/points.csv"), 404)
    assert client.get("/v1/reports/..%2F..%2Fetc").status_code in (404, 422)


def test_web_page(client):
    r = client.get("/")
    assert r.status_code == 200 and '<form action="/form?csrf=' in r.text and "groove.tangent" in r.text
    assert '<form action="/toolpath-form"' in r.text
    csrf = csrf_of(client)
    r = client.post(
        "/toolpath-form",
        data={"technique": "b", "format": "csv", "scallop": "0.02", "curvature_aware": "on", "csrf": csrf},
        timeout=300,
    )
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv") and r.text.count("\n") > 1000
    r = client.post("/toolpath-form", data={"technique": "a", "scallop": "-1", "csrf": csrf})
    assert r.status_code == 422 and "scallop" in r.text
    r = client.post(
        "/form",
        params={"csrf": csrf},
        files={"file": ("path.nc", flat_zigzag_gcode())},
        data={"tool_radius": "5", "grid_step": "1", "csrf": csrf},
        follow_redirects=False,
    )
    assert r.status_code == 303 and r.headers["location"].startswith("/reports/")
    page = client.get(r.headers["location"]).text
    assert "Verdict" in page or "refresh" in page
    r = client.post(
        "/form",
        params={"csrf": csrf},
        files={"file": ("bad.nc", b"G21\nG0 X0 Y0 Z5\nG1 G41 D1 X1 F100\n")},  # an entry shorter than R 5
        data={"tool_radius": "5", "csrf": csrf},
    )
    assert r.status_code == 422 and "compensation" in r.text
    # without the page's token, a form post is refused (another site cannot post it)
    r = client.post("/form", files={"file": ("path.nc", flat_zigzag_gcode())}, data={"tool_radius": "5"})
    assert r.status_code == 403 and "CSRF" in r.text


@pytest.mark.slow
def test_restart_keeps_reports_and_a_killed_worker_fails_its_job(tmp_path, servers):
    data = tmp_path / "data"
    data.mkdir()
    with servers.new(data, workers=1, queue_size=2) as s:
        with s.client() as c:
            done = c.post("/v1/reports", params={"tool_radius": 5, "grid_step": 1}, content=flat_zigzag_gcode())
            assert done.status_code == 201
            rid = done.json()["id"]
            # a long job; kill the worker computing it
            r = c.post("/v1/reports", params={"tool_radius": 5, "grid_step": 0.05}, content=flat_zigzag_gcode())
            assert r.status_code == 202
            long_id = r.json()["id"]
            t0 = time.time()
            while c.get(f"/v1/reports/{long_id}").json()["status"] != "running":
                assert time.time() - t0 < 60
                time.sleep(0.2)
            # the queue holds 2: one running, one more queued, then 503
            q = c.post("/v1/reports", params={"tool_radius": 5, "grid_step": 0.05}, content=flat_zigzag_gcode())
            assert q.status_code == 202
            busy = c.post("/v1/reports", params={"tool_radius": 5, "grid_step": 0.05}, content=flat_zigzag_gcode())
            assert_problem(busy, 503)
            assert int(busy.headers["retry-after"]) > 0
            for pid in s.children():
                os.kill(pid, signal.SIGKILL)
            failed = wait_done(c, f"/v1/reports/{long_id}", timeout=60)
            assert failed["status"] == "failed" and "died" in failed["error"]["detail"]
            assert failed["error"]["status"] == 500
            queued_id = q.json()["id"]
        # crash the service while the queued job runs: it must end failed, with a reason
        with s.client() as c:
            t0 = time.time()
            while c.get(f"/v1/reports/{queued_id}").json()["status"] != "running":
                assert time.time() - t0 < 120
                time.sleep(0.2)
        s.stop(signal.SIGKILL)
    with servers.new(data, workers=1) as s, s.client() as c:
        kept = c.get(f"/v1/reports/{rid}")
        assert kept.status_code == 200 and kept.json()["status"] == "done"
        assert c.get(f"/v1/reports/{rid}/map.png").status_code == 200
        interrupted = c.get(f"/v1/reports/{queued_id}").json()
        assert interrupted["status"] == "failed" and "stopped" in interrupted["error"]["detail"]
