"""Two API processes on one store — a real PostgreSQL and a shared data folder: a report posted
to one is read, followed (server-sent events) and deleted through the other; a job cancelled
through the other stops; the jobs of one that is killed are taken over by the other and run
once, and a pile-up of jobs that three dispatchers hold at once is run once."""

import contextlib
import os
import re
import signal
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from tests.helpers.http import flat_zigzag_gcode
from tests.helpers.postgres import postgres_url
from tests.helpers.server import Server, wait_done

SMALL = {"tool_radius": 5, "grid_step": 0.5, "region": "4,3,10,5"}
LONG = {"tool_radius": 5, "grid_step": 0.05}
MEDIUM = {"tool_radius": 5, "grid_step": 0.1}


def started(client: httpx.Client, params: dict) -> str:
    """A job of the flat zig-zag posted with these parameters, once its worker runs it: its id."""
    rid = client.post("/v1/reports", params=params, content=flat_zigzag_gcode()).json()["id"]
    t0 = time.time()
    while client.get(f"/v1/reports/{rid}").json()["status"] != "running":
        assert time.time() - t0 < 60
        time.sleep(0.2)
    return rid


@pytest.fixture
def two(tmp_path, postgres):
    data = tmp_path / "shared"
    data.mkdir()
    with postgres_url(postgres) as url:
        # every job answered 202 (none waited for): what is queued when, is the test's to say
        env = {"database_url": url, "workers": 1, "dispatcher_dead_after_s": 4, "sync_max_grid_points": 0}
        with Server(data, **env) as a, Server(data, **env) as b:
            yield a, b


@pytest.mark.slow
def test_a_report_of_one_is_read_followed_and_deleted_through_the_other(two):
    a, b = two
    with a.client() as ca, b.client() as cb:
        r = ca.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())
        assert r.status_code == 202, r.text
        rid = r.json()["id"]
        wait_done(ca, f"/v1/reports/{rid}")
        got = cb.get(f"/v1/reports/{rid}")
        assert got.status_code == 200 and got.json()["verdict"] == "certified"
        assert cb.get(f"/v1/reports/{rid}/points.csv").status_code == 200  # the shared folder
        # a job queued at one, followed through the other until it ends
        r = ca.post("/v1/reports", params={**SMALL, "grid_step": 0.1}, content=flat_zigzag_gcode())
        assert r.status_code in (201, 202)
        follow = r.json()["id"]
        with httpx.stream("GET", f"{b.url}/v1/reports/{follow}/events", timeout=120) as events:
            kinds = [line.split(": ", 1)[1] for line in events.iter_lines() if line.startswith("event: ")]
        assert kinds[-1] == "done"
        assert cb.delete(f"/v1/reports/{rid}").status_code == 204
        assert ca.get(f"/v1/reports/{rid}").status_code == 404
        # a long job of one, cancelled through the other: it stops there
        long_id = started(ca, LONG)
        assert cb.post(f"/v1/reports/{long_id}/cancel").status_code == 200
        assert ca.get(f"/v1/reports/{long_id}").json()["status"] == "cancelled"
        # the worker of a is free again: a small job there is done at once
        r = ca.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode(y1=5))
        assert wait_done(ca, f"/v1/reports/{r.json()['id']}", timeout=90)["status"] == "done"


@pytest.mark.slow
def test_the_jobs_of_a_killed_api_process_are_taken_over_and_run_once(two):
    a, b = two
    with a.client() as ca, b.client() as cb:
        # a's one worker is busy with a long job; two more wait in its queue
        long_id = started(ca, LONG)
        waiting = [ca.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode(y1=y)).json()["id"] for y in (5, 6)]
        assert [ca.get(f"/v1/reports/{rid}").json()["status"] for rid in waiting] == ["queued", "queued"]
        a.stop(signal.SIGKILL)
        for rid in waiting:  # b takes them over once a has been silent for 4 s
            done = wait_done(cb, f"/v1/reports/{rid}", timeout=180)
            assert done["status"] == "done", done
        failed = wait_done(cb, f"/v1/reports/{long_id}", timeout=60)
        assert failed["status"] == "failed" and "stopped" in failed["error"]["detail"]


@pytest.mark.slow
def test_a_pile_up_held_by_three_dispatchers_at_once_is_run_once(tmp_path, postgres):
    """Three API processes, one worker each, on one PostgreSQL. A dozen jobs pile up at one of
    them (posted at the same moment, its worker busy), then that process freezes (SIGSTOP)
    past the time after which the others count it dead: the two others adopt its queue at
    the same moment, and when it wakes up it still holds the same jobs in its own queue. Three
    dispatchers then hand the same jobs to their workers. Every job ends done, and the workers'
    logs show each one claimed exactly once, the woken one having tried every job it held."""
    data = tmp_path / "shared"
    data.mkdir()
    with postgres_url(postgres) as url:
        env = {"database_url": url, "workers": 1, "dispatcher_dead_after_s": 3, "sync_max_grid_points": 0}
        with contextlib.ExitStack() as running:
            servers = [running.enter_context(Server(data, **env)) for _ in range(3)]
            a, b, c = servers
            with a.client() as ca, b.client() as cb:
                # a job of some seconds: when a wakes up its worker is soon free again, and
                # takes its queue while the adopter still works through the pile
                busy_id = started(ca, MEDIUM)

                def post(y: float) -> str:
                    with a.client() as client:
                        r = client.post("/v1/reports", params={**SMALL, "region": "0,0,60,60"},
                                        content=flat_zigzag_gcode(y1=y))  # fmt: skip
                        assert r.status_code == 202, r.text
                        return r.json()["id"]

                with ThreadPoolExecutor(12) as pool:
                    pile = list(pool.map(post, [5 + 0.1 * k for k in range(12)]))
                assert len(set(pile)) == 12
                os.killpg(a.proc.pid, signal.SIGSTOP)  # the server and its worker
                t0 = time.time()
                while cb.get(f"/v1/reports/{pile[0]}").json()["status"] == "queued":  # adopted, started
                    assert time.time() - t0 < 60
                    time.sleep(0.2)
                os.killpg(a.proc.pid, signal.SIGCONT)
                ends = [wait_done(cb, f"/v1/reports/{rid}", timeout=240) for rid in pile]
                assert [e["status"] for e in ends] == ["done"] * 12, ends
                # the job a was running when it froze was failed by the adopter; a's worker,
                # awake again, is stopped (it cannot turn it back into a report)
                assert wait_done(cb, f"/v1/reports/{busy_id}", timeout=120)["status"] == "failed"
                t0 = time.time()
                while (
                    "taken over: another dispatcher counted this one gone"
                    not in (data.parent / f"server-{a.port}.log").read_text()
                ):
                    assert time.time() - t0 < 60
                    time.sleep(0.5)

                def tried_at_a() -> int:  # a's worker, done with that job, goes through its queue
                    log = (data.parent / f"server-{a.port}.log").read_text()
                    return sum(1 for rid in pile if re.search(rf"job {rid}: (claimed by|not queued)", log))

                t0 = time.time()
                while tried_at_a() < len(pile):
                    assert time.time() - t0 < 240, tried_at_a()
                    time.sleep(0.5)
        logs = [(data.parent / f"server-{s.port}.log").read_text() for s in servers]
        for rid in pile:
            claims = sum(len(re.findall(rf"job {rid}: claimed by worker", log)) for log in logs)
            assert claims == 1, (rid, claims)
