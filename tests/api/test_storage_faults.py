"""Storage faults on a real server whose data directory is a small tmpfs: filled to the last
byte, made read-only, left with half-made folders. The dispatcher survives, the job in flight
fails with the real reason, the API answers 507/503 meanwhile, /readyz says so, and all of it
passes once the fault does, without a restart."""

import os
import sqlite3
import time
from contextlib import ExitStack

import pytest

from tests.helpers.faults import full_disk, long_job, remount, status_of, stopped, tmpfs, wait_for
from tests.helpers.http import SMALL, assert_problem, flat_zigzag_gcode

pytestmark = pytest.mark.slow


def ready(c) -> bool:
    return c.get("/readyz").status_code == 200


def not_ready(c):
    r = c.get("/readyz")
    return r if r.status_code == 503 else None


def rows_and_folders(data) -> tuple[set[str], set[str]]:
    db = sqlite3.connect(data / "millcert.sqlite3")
    try:
        rows = {r[0] for r in db.execute("SELECT id FROM reports")}
    finally:
        db.close()
    return rows, {p.name for p in (data / "reports").iterdir()}


def test_a_full_disk_fails_the_job_in_flight_with_its_reason_and_then_passes(servers):
    with tmpfs(96) as data:
        with servers.new(data, workers=1, queue_size=4, min_free_bytes=1_000_000) as s:
            with s.client() as c:
                assert c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode()).status_code == 201
                rid = long_job(c)
                wait_for(lambda: status_of(c, rid) == "running")
                (worker,) = s.children()
                with ExitStack() as fault:
                    with stopped([worker]):  # filled while the worker waits: the fault meets it mid-job
                        fault.enter_context(full_disk(data))
                    r = wait_for(lambda: not_ready(c), timeout=30)
                    assert "full" in r.json()["detail"]
                    body = assert_problem(c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode()), 507)
                    assert body["type"].endswith(":storage") and "full" in body["detail"]
                    assert str(data) not in body["detail"]
                    r = c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())
                    assert r.headers.get("retry-after")
                    assert c.get("/healthz").status_code == 200  # alive all along
                    assert status_of(c, rid) == "running"  # its end cannot be written yet
                    # the disk stays full until the job has met the fault (its worker logs it)
                    log = data.parent / f"server-{s.port}.log"
                    wait_for(lambda: f"task check {rid}: its end could not be recorded" in log.read_text(), 300)
                wait_for(lambda: ready(c), timeout=30)
                # the job in flight failed with the reason once that could be written
                wait_for(lambda: status_of(c, rid) == "failed", timeout=120)
                job = c.get(f"/v1/reports/{rid}").json()
                assert job["error"]["status"] == 507 and "full" in job["error"]["detail"]
                # and the service works again, without a restart: a new job is computed
                r = c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())
                assert r.status_code == 201 and r.json()["status"] == "done"
                assert c.get(f"/v1/reports/{r.json()['id']}/points.csv").status_code == 200
            rows, folders = rows_and_folders(data)
            assert folders <= rows, folders - rows  # no folder without its row


def test_a_read_only_data_dir_answers_503_and_passes_when_writable_again(servers):
    with tmpfs(64) as data:
        with servers.new(data, workers=1, queue_size=4, min_free_bytes=1_000_000) as s:
            with s.client() as c:
                done = c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())
                assert done.status_code == 201
                remount(data, "ro")
                try:
                    r = wait_for(lambda: not_ready(c), timeout=30)
                    assert "read-only" in r.json()["detail"]
                    r = c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())
                    assert r.status_code in (503, 507) and r.headers["content-type"].startswith(
                        "application/problem+json"
                    )
                    assert "readonly" not in r.text and str(data) not in r.text
                finally:
                    remount(data, "rw")
                wait_for(lambda: ready(c), timeout=30)
                for _ in range(3):  # every post works again: no connection was left in a read-only state
                    r = c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())
                    assert r.status_code == 201, r.text
                assert c.get(f"/v1/reports/{done.json()['id']}").json()["status"] == "done"


def test_leftovers_of_interrupted_creations_are_swept_at_start(tmp_path, servers):
    data = tmp_path / "data"
    with servers.new(data, workers=1) as s:
        with s.client() as c:
            kept = c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode()).json()["id"]
            lost = c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode()).json()["id"]
    reports = data / "reports"
    (reports / (".new-" + "a" * 32)).mkdir()  # a creation killed before its rename
    (reports / ("b" * 32)).mkdir()  # a folder whose row never came
    (reports / ("b" * 32) / "upload.bin").write_bytes(b"G0")
    for f in (reports / lost).iterdir():  # a job whose files are gone
        f.unlink()
    (reports / lost).rmdir()
    hour_ago = time.time() - 3600  # left by a process killed a while ago
    # a worker killed while writing the points of a job that ended since (run again by another
    # process), and a cluster's orphaned merge: half-written files in the job's folder
    (reports / kept / ".points.parquet.999.check").write_bytes(b"PAR1")
    (reports / kept / ".result.npz.999.7f00.tmp").write_bytes(b"PK")
    (reports / kept / ".points.csv.999.ab12cd34.tmp").write_bytes(b"x,y")
    for name in (".new-" + "a" * 32, "b" * 32, *(f"{kept}/{f.name}" for f in (reports / kept).glob(".*"))):
        os.utime(reports / name, (hour_ago, hour_ago))
    (reports / kept / ".points.parquet.998.check").write_bytes(b"PAR1")  # just written: kept
    (reports / (".new-" + "c" * 32)).mkdir()  # just made: maybe another API process's, now
    files_before = {p.name for p in (reports / kept).iterdir() if not p.name.startswith(".")}
    with servers.new(data, workers=1) as s:
        with s.client() as c:
            names = {p.name for p in reports.iterdir()}
            assert names == {kept, ".new-" + "c" * 32}
            inside = {p.name for p in (reports / kept).iterdir()}
            assert inside == files_before | {".points.parquet.998.check"}
            assert c.get(f"/v1/reports/{kept}").json()["status"] == "done"
            job = c.get(f"/v1/reports/{lost}").json()
            assert job["status"] == "damaged" and "missing" in job["error"]["detail"]
