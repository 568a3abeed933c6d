"""The service on a Dask cluster over real HTTP: `dask scheduler` and `dask worker` as their own
processes, the API with MILLCERT_DASK_SCHEDULER; a report through the cluster equals the one the
local pool makes; with the scheduler killed, a report fails with the reason and the API answers."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.helpers.http import flat_zigzag_gcode
from tests.helpers.processes import end_with_parent
from tests.helpers.server import free_port, wait_done

pytest.importorskip("distributed")
DASK = str(Path(sys.executable).with_name("dask"))
PARAMS = {"tool_radius": 5, "grid_step": 0.5, "region": "0,0,40,30"}


def _start(args: list[str], log: Path) -> subprocess.Popen:
    with open(log, "ab") as out:  # the child has its own descriptor
        return subprocess.Popen([DASK, *args], stdout=out, stderr=subprocess.STDOUT, preexec_fn=end_with_parent)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _report(rep: dict) -> str:
    rep = {k: v for k, v in rep.items() if k not in ("id", "timings", "created", "updated", "links")}
    return json.dumps(rep, sort_keys=True)


@pytest.mark.slow
def test_reports_through_a_dask_cluster_and_a_scheduler_that_dies(tmp_path, server, servers):
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = _start(["scheduler", "--port", str(port), "--no-dashboard"], tmp_path / "scheduler.log")
    worker = None
    data = tmp_path / "data"
    data.mkdir()
    s = servers.new(data, workers=1, dask_scheduler=address)
    try:
        time.sleep(2)
        worker = _start(
            ["worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"], tmp_path / "worker.log"
        )
        s.start()
        with s.client() as c, server.client() as local:
            r = c.post("/v1/reports", params=PARAMS, content=flat_zigzag_gcode())
            assert r.status_code in (201, 202), r.text
            via_dask = wait_done(c, f"/v1/reports/{r.json()['id']}")
            assert via_dask["status"] == "done", via_dask
            r = local.post("/v1/reports", params=PARAMS, content=flat_zigzag_gcode())
            here = wait_done(local, f"/v1/reports/{r.json()['id']}")
            assert _report(via_dask) == _report(here)  # the same report, through either engine
            # its files were written by the cluster's merge task, in the shared data folder
            for name in ("map.png", "points.csv"):
                got = c.get(f"/v1/reports/{via_dask['id']}/{name}")
                assert got.status_code == 200 and got.content == local.get(f"/v1/reports/{here['id']}/{name}").content
            folder = data / "reports" / via_dask["id"]
            assert {"points.parquet", "result.npz"} <= {p.name for p in folder.iterdir()}
            assert not [p.name for p in folder.iterdir() if p.name.startswith(".")]  # no worker's file left
            _stop(scheduler)
            r = c.post("/v1/reports", params=PARAMS, content=flat_zigzag_gcode(y1=8))
            failed = wait_done(c, f"/v1/reports/{r.json()['id']}", timeout=120)
            assert failed["status"] == "failed" and failed["error"]["status"] == 503
            assert address in failed["error"]["detail"]
            assert c.get("/healthz").status_code == 200
    finally:
        s.stop()
        for p in (worker, scheduler):
            if p is not None:
                _stop(p)
