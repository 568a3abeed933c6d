"""Pile-ups, kills and races against a real server with real concurrent clients: the queue's
bound holds, /healthz answers while every worker and thread is busy, hundreds of followers
of one job get its end, first requests of a derived file race safely, a killed server leaves
no worker behind, and a worker over its memory limit is stopped with the reason."""

import asyncio
import os
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np
import pytest

from service.check.params import CheckParams
from service.runtime.jobs import PoolConfig, Task, WorkerPool
from service.runtime.storage import Store
from service.toolpath.model import Toolpath
from tests.helpers.faults import long_job, status_of, wait_for
from tests.helpers.http import SMALL, flat_zigzag_gcode

# its module-scoped fixtures are built once: every test of the module on one xdist worker
pytestmark = pytest.mark.xdist_group("busy-server")


class Pinger:
    """/healthz asked every 50 ms from a thread while the block runs: every answer and the
    longest wait."""

    def __init__(self, url: str):
        self.url, self.times, self.failures = url, [], []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        with httpx.Client(base_url=self.url, timeout=30) as c:
            while not self._stop.is_set():
                t = time.perf_counter()
                try:
                    ok = c.get("/healthz").status_code == 200
                except httpx.HTTPError as exc:
                    ok = False
                    self.failures.append(repr(exc))
                if ok:
                    self.times.append(time.perf_counter() - t)
                time.sleep(0.05)

    def __enter__(self) -> "Pinger":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


@pytest.fixture(scope="module")
def busy_server(tmp_path_factory, servers):
    with servers.new(tmp_path_factory.mktemp("busy"), workers=2, queue_size=8, sync_timeout_s=120) as s:
        yield s


def test_a_pile_up_of_small_posts_keeps_the_queue_bound_and_healthz(busy_server):
    s = busy_server
    with s.client() as c:
        long_ids = [long_job(c), long_job(c)]  # both workers busy
        wait_for(lambda: all(status_of(c, r) == "running" for r in long_ids))

        def post(_):
            with httpx.Client(base_url=s.url, timeout=180) as cc:
                return cc.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())

        with Pinger(s.url) as ping, ThreadPoolExecutor(50) as ex:
            answers = list(ex.map(post, range(50)))
        codes = [r.status_code for r in answers]
        accepted = [r for r in answers if r.status_code in (201, 202)]
        refused = [r for r in answers if r.status_code == 503]
        assert len(accepted) + len(refused) == 50, codes
        assert len(accepted) <= 8 - 2  # the bound held: two slots were the long jobs'
        assert all(r.headers.get("retry-after") for r in refused)
        assert all(r.json()["type"].endswith(":busy") for r in refused)
        assert ping.times and not ping.failures  # /healthz answered throughout
        # nothing lost, nothing twice: the store holds exactly the accepted jobs and the long ones
        listed = {j["id"] for j in c.get("/v1/reports", params={"limit": 500}).json()["items"]}
        ids = {r.json()["id"] for r in accepted}
        assert ids | set(long_ids) <= listed and len(ids) == len(accepted)
        for rid in long_ids:  # their work is done: they held the workers through the pile-up
            assert c.post(f"/v1/reports/{rid}/cancel").status_code in (200, 202, 409)  # 409: ended already
        for rid in ids:
            assert wait_for(lambda rid=rid: status_of(c, rid) == "done", timeout=300)
        for rid in long_ids:
            assert wait_for(lambda rid=rid: status_of(c, rid) in ("cancelled", "done"), timeout=120)
        print(f"healthz during the pile-up: {len(ping.times)} answers, longest {max(ping.times) * 1000:.0f} ms")


def test_hundreds_of_followers_of_one_job_all_see_its_end(busy_server):
    s = busy_server
    with s.client() as c:
        r = c.post("/v1/reports", params={"tool_radius": 5, "grid_step": 0.25}, content=flat_zigzag_gcode())
        assert r.status_code == 202
        rid = r.json()["id"]

    async def follow(client: httpx.AsyncClient) -> str:
        last = ""
        async with client.stream("GET", f"/v1/reports/{rid}/events") as resp:
            assert resp.status_code == 200
            async for line in resp.aiter_lines():
                if line.startswith("event:"):
                    last = line.split(":", 1)[1].strip()
                    if last in ("done", "failed"):
                        return last
        return last

    async def main() -> list[str]:
        limits = httpx.Limits(max_connections=400, max_keepalive_connections=400)
        async with httpx.AsyncClient(base_url=s.url, timeout=300, limits=limits) as client:
            return await asyncio.gather(*(follow(client) for _ in range(300)))

    with Pinger(s.url) as ping:
        ends = asyncio.run(main())
    assert ends == ["done"] * 300
    assert ping.times and not ping.failures


def test_concurrent_first_requests_of_a_derived_file_get_the_same_file(busy_server):
    s = busy_server
    with s.client() as c:
        r = c.post("/v1/reports", params={"tool_radius": 5, "grid_step": 0.5}, content=flat_zigzag_gcode())
        rid = r.json()["id"]
        wait_for(lambda: status_of(c, rid) == "done", timeout=300)
    with ThreadPoolExecutor(5) as ex:
        got = list(ex.map(lambda _: httpx.get(f"{s.url}/v1/reports/{rid}/points.csv", timeout=120), range(5)))
    assert [g.status_code for g in got] == [200] * 5
    assert len({g.content for g in got}) == 1 and got[0].text.startswith("x,y,")
    leftovers = [p.name for p in (s.data_dir / "reports" / rid).iterdir() if p.name.endswith(".tmp")]
    assert not leftovers


@pytest.mark.slow
def test_a_killed_server_leaves_no_worker_and_its_jobs_stay_failed(tmp_path, servers):
    data = tmp_path / "data"
    with servers.new(data, workers=1) as s:
        with s.client() as c:
            rid = long_job(c)
            wait_for(lambda: status_of(c, rid) == "running")
        workers = s.children()
        assert workers
        os.kill(s.proc.pid, signal.SIGKILL)  # the server only, as an OOM killer would
        s.proc.wait()
        wait_for(lambda: not any(Path(f"/proc/{p}").exists() for p in workers), timeout=20)
    with servers.new(data, workers=1) as s2:
        with s2.client() as c:
            job = c.get(f"/v1/reports/{rid}").json()
            assert job["status"] == "failed" and job["error"]["title"] == "Interrupted"
            time.sleep(3)  # an orphan, had it lived, would have written its end by now
            again = c.get(f"/v1/reports/{rid}").json()
            assert again["status"] == "failed" and again["error"] == job["error"]


def test_a_worker_over_its_memory_limit_is_stopped_and_its_job_fails_with_the_reason(tmp_path):
    # a real pool with a limit below what a warm worker holds: the first job crosses it
    store = Store(tmp_path)
    pool = WorkerPool(PoolConfig(tmp_path, workers=1, job_memory_bytes=100 << 20), store)
    pool.start()
    try:
        pts = np.array([[1.0, 1.0, 0.0], [4.0, 1.0, 0.0]])
        path = Toolpath(pts, np.zeros(2, bool), np.full(2, np.nan), np.arange(1, 3), np.zeros(2, bool))
        rid = store.create({"check": CheckParams(5.0, grid_step=0.2).as_json()}, "a.nc", b"", path)
        error = pool.submit(Task("check", rid)).result(timeout=300)
        assert error is not None and "memory limit" in error["detail"]
        rec = store.get(rid)
        assert rec.status == "failed" and "MILLCERT_JOB_MEMORY_BYTES" in rec.error["detail"]
        wait_for(lambda: pool.ready, timeout=120)  # a new worker took its place
    finally:
        pool.stop()
