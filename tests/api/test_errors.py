"""Internal errors never reach a client as a traceback: a 500 and a failed job carry an error
id, and the log has the traceback under that id."""

import json
import logging
import re

import numpy as np

from api.schemas import JobOut
from service.check.params import CheckParams
from service.runtime.storage import Store
from service.runtime.work import run_job
from service.toolpath.model import Toolpath
from tests.helpers.http import assert_problem, flat_zigzag_gcode


def test_an_internal_error_is_a_500_with_an_error_id_in_the_log(client, server):
    # a report.json that matches its checksum but not its shape: the server's own bug
    r = client.post("/v1/reports", params={"tool_radius": 5, "grid_step": 1}, content=flat_zigzag_gcode())
    assert r.status_code == 201, r.text
    rid = r.json()["id"]
    store = Store(server.data_dir)
    store.add_files(rid, {"report.json": store.write_file(rid, "report.json", b"[1, 2]")})
    body = assert_problem(client.get(f"/v1/reports/{rid}"), 500)
    eid = body["error_id"]
    assert re.fullmatch(r"[0-9a-f]{12}", eid)
    assert eid in body["detail"]
    # nothing of the exception (its type, its text, a path) in the answer
    assert "TypeError" not in json.dumps(body) and str(server.data_dir) not in json.dumps(body)
    server.log.flush()
    log = (server.data_dir.parent / f"server-{server.port}.log").read_text()
    at = log.index(f"error {eid}")
    assert "Traceback" in log[at:]


def test_a_job_that_fails_inside_stores_an_error_id_not_a_traceback(tmp_path, caplog):
    store = Store(tmp_path)
    pts = np.array([[1.0, 1.0, 0.0], [4.0, 1.0, 0.0]])
    path = Toolpath(pts, np.zeros(2, bool), np.full(2, np.nan), np.arange(1, 3), np.zeros(2, bool))
    params = CheckParams(5.0).as_json()
    del params["grid_step"]  # a request the service itself stored wrong: a bug, not the user's error
    rid = store.create({"check": params}, "a.nc", b"", path)
    with caplog.at_level(logging.ERROR, logger="millcert.jobs"):
        run_job(store, rid)
    rec = store.get(rid)
    assert rec.status == "failed" and rec.error["status"] == 500
    eid = rec.error["error_id"]
    assert "trace" not in rec.error and "grid_step" not in rec.error["detail"] and eid in rec.error["detail"]
    logged = [r for r in caplog.records if eid in r.getMessage()]
    assert logged and logged[0].exc_info is not None
    assert "Traceback" in caplog.text
    from api.views import job_json

    JobOut.model_validate(job_json(rec))  # the failed job as the API shows it matches its schema
