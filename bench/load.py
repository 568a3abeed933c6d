"""Load runs on loopback against a real server (started here, its own data folder), each with
/healthz asked every 20 ms from a separate process (so that the load's own threads do not
slow the measurement), and the store checked afterwards: every accepted job ends done, none
is lost, none is there twice.

    steady    20 clients post small toolpaths for 60 s
    pileup    both workers busy with large jobs, then 50 simultaneous small posts
    sse       2,500 followers of one job's server-sent events
    toolpath  one whole-part technique-a toolpath, then 45 small ones at once
    uploads   40 uploads of a 500 KB program at the same moment (read by the reader processes)

Usage: python bench/load.py [scenario ...]   (default: all). Goal: /healthz p99 < 100 ms
during each, no error but the 503s of a full queue, nothing lost or duplicated.
"""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tests.helpers.http import flat_zigzag_gcode  # noqa: E402
from tests.helpers.server import Server  # noqa: E402

SMALL = {"tool_radius": 5, "grid_step": 1}
LARGE = {"tool_radius": 5, "grid_step": 0.1}


def _ping(url: str, stop: mp.Event, out: mp.Queue) -> None:  # type: ignore[valid-type]
    pings, failures = [], 0  # (when, how long)
    with httpx.Client(base_url=url, timeout=30) as c:
        while not stop.is_set():
            t = time.perf_counter()
            try:
                ok = c.get("/healthz").status_code == 200
            except httpx.HTTPError:
                ok = False
            if ok:
                pings.append((time.time(), time.perf_counter() - t))
            else:
                failures += 1
            time.sleep(0.02)
    out.put((pings, failures))


def _quantiles(times: list[float], prefix: str = "") -> dict:
    times = sorted(times)
    q = lambda f: times[min(len(times) - 1, int(f * len(times)))] * 1000 if times else float("nan")  # noqa: E731
    return {f"{prefix}p50_ms": q(0.5), f"{prefix}p99_ms": q(0.99), f"{prefix}max_ms": q(1.0)}


def with_pings(url: str, work: Callable[[], dict]) -> dict:
    """Run work() while /healthz is timed; a result's `steady` (start, end) also gives the
    figures of that span alone."""
    ctx = mp.get_context("spawn")
    stop, out = ctx.Event(), ctx.Queue()
    p = ctx.Process(target=_ping, args=(url, stop, out))
    p.start()
    time.sleep(1.0)
    try:
        result = work()
    finally:
        stop.set()
        pings, failures = out.get(timeout=60)
        p.join()
    figures = {"healthz": len(pings), **_quantiles([d for _, d in pings]), "ping_fail": failures}
    if "steady" in result:
        t0, t1 = result.pop("steady")
        figures.update(_quantiles([d for t, d in pings if t0 <= t <= t1], "steady_"))
    return {**result, **figures}


def settle(c: httpx.Client, ids: list[str], timeout: float = 600) -> dict:
    """Wait for every job; count the lost (not found or failed) and the duplicated."""
    lost, deadline = 0, time.time() + timeout
    for rid in ids:
        while True:
            r = c.get(f"/v1/reports/{rid}")
            if r.status_code != 200:
                lost += 1
                break
            status = r.json()["status"]
            if status not in ("queued", "running"):
                lost += status != "done"
                break
            if time.time() > deadline:
                lost += 1
                break
            time.sleep(0.2)
    listed = [j["id"] for j in c.get("/v1/reports", params={"limit": 500}).json()["items"]]
    return {"accepted": len(ids), "lost": lost, "duplicated": len(listed) - len(set(listed))}


def steady(s: Server, clients: int = 20, seconds: float = 60.0) -> dict:
    bodies = [flat_zigzag_gcode(2 + k, 12 + k, 2, 6) for k in range(clients)]
    ids, errors, lock = [], [], threading.Lock()
    stop = time.time() + seconds

    def client(k: int) -> None:
        with httpx.Client(base_url=s.url, timeout=120) as c:
            while time.time() < stop:
                r = c.post("/v1/reports", params=SMALL, content=bodies[k])
                with lock:
                    (ids.append(r.json()["id"]) if r.status_code in (201, 202) else errors.append(r.status_code))

    def work() -> dict:
        t0 = time.perf_counter()
        with ThreadPoolExecutor(clients) as ex:
            list(ex.map(client, range(clients)))
        wall = time.perf_counter() - t0
        return {"reports_per_s": len(ids) / wall, "errors": len(errors)}

    out = with_pings(s.url, work)
    with s.client() as c:
        out.update(settle(c, ids))
    return out


def pileup(s: Server, posts: int = 50) -> dict:
    with s.client() as c:
        long_ids = [c.post("/v1/reports", params=LARGE, content=flat_zigzag_gcode()).json()["id"] for _ in range(2)]

    def post(_: int) -> httpx.Response:
        with httpx.Client(base_url=s.url, timeout=300) as cc:
            return cc.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())

    def work() -> dict:
        with ThreadPoolExecutor(posts) as ex:
            answers = list(ex.map(post, range(posts)))
        work.ids = [r.json()["id"] for r in answers if r.status_code in (201, 202)]  # type: ignore[attr-defined]
        other = [r.status_code for r in answers if r.status_code not in (201, 202, 503)]
        return {"busy_503": sum(r.status_code == 503 for r in answers), "errors": len(other)}

    out = with_pings(s.url, work)
    with s.client() as c:
        out.update(settle(c, long_ids + work.ids))  # type: ignore[attr-defined]
    return out


def uploads(s: Server, posts: int = 40) -> dict:
    """40 uploads of a 500 KB program (20,000 moves) at once: each read, expanded and costed
    by a reader process, none on the API's; a report each (a window of the part), or 503 when
    the queue is full."""
    lines = [f"G1 X{(k % 200) * 0.5:.3f} Y{k // 200 * 0.5:.3f} Z0. F1000." for k in range(20_000)]
    program = ("G21 G90 G17\nG0 X0 Y0 Z5\n" + "\n".join(lines) + "\nM30\n").encode()

    def post(_: int) -> httpx.Response:
        with httpx.Client(base_url=s.url, timeout=300) as cc:
            return cc.post("/v1/reports", params={**SMALL, "region": "0,0,50,50"}, content=program)

    def work() -> dict:
        t0 = time.time()
        with ThreadPoolExecutor(posts) as ex:
            answers = list(ex.map(post, range(posts)))
        work.ids = [r.json()["id"] for r in answers if r.status_code in (201, 202)]  # type: ignore[attr-defined]
        other = [r.status_code for r in answers if r.status_code not in (201, 202, 503)]
        return {"kb": len(program) // 1000, "busy_503": sum(r.status_code == 503 for r in answers),
                "errors": len(other), "steady": (t0, time.time())}  # fmt: skip

    out = with_pings(s.url, work)
    with s.client() as c:
        out.update(settle(c, work.ids))  # type: ignore[attr-defined]
    return out


def sse(s: Server, followers: int = 2500) -> dict:
    """Followers of one whole-part job at 0.1 mm; `steady_*`: /healthz while all of them are
    connected (the connection burst itself loads this 2-core machine's client side too)."""
    with s.client() as c:
        rid = c.post("/v1/reports", params=LARGE, content=flat_zigzag_gcode()).json()["id"]
    connected: list[float] = []
    ended: list[float] = []

    host, port = "127.0.0.1", s.port
    request = f"GET /v1/reports/{rid}/events HTTP/1.1\r\nHost: {host}\r\n\r\n".encode()

    async def follow() -> str:
        # a bare asyncio client: httpx's pool costs O(n) per request at 2,500 connections
        last = ""
        try:
            reader, writer = await asyncio.open_connection(host, port, limit=1 << 20)
            writer.write(request)
            await writer.drain()
            while line := await reader.readline():
                if line.startswith(b"event:"):
                    if not last:
                        connected.append(time.time())
                    last = line[6:].strip().decode()
                    if last in ("done", "failed"):
                        ended.append(time.time())
                        break
            writer.close()
        except OSError as exc:
            return repr(exc)
        return last

    async def main() -> list[str]:
        return await asyncio.gather(*(follow() for _ in range(followers)))

    def work() -> dict:
        ends = asyncio.run(main())
        steady = (max(connected), min(ended)) if connected and ended else (0.0, 0.0)
        return {
            "followers": followers,
            "saw_done": ends.count("done"),
            "errors": followers - ends.count("done"),
            "steady_s": steady[1] - steady[0],
            "steady": steady,
        }

    out = with_pings(s.url, work)
    with s.client() as c:
        out.update(settle(c, [rid]))
    return out


def toolpath(s: Server, small: int = 45) -> dict:
    def get(window: list[float] | None) -> int:
        body = {"technique": "a", "format": "csv"} | ({"window": window} if window else {})
        with httpx.Client(base_url=s.url, timeout=900) as c:
            return c.post("/v1/toolpaths", json=body).status_code

    def work() -> dict:
        with ThreadPoolExecutor(small + 1) as ex:
            whole = ex.submit(get, None)
            time.sleep(0.5)
            codes = list(ex.map(get, [[60 + k, 60, 62 + k, 62] for k in range(small)]))
            codes.append(whole.result())
        return {
            "ok": codes.count(200),
            "busy_503": codes.count(503),
            "errors": len(codes) - codes.count(200) - codes.count(503),
        }

    return with_pings(s.url, work)


SCENARIOS = {"steady": steady, "pileup": pileup, "sse": sse, "toolpath": toolpath, "uploads": uploads}


def main(names: list[str]) -> int:
    bad = 0
    for name in names or list(SCENARIOS):
        with tempfile.TemporaryDirectory() as d:
            data = Path(d) / "data"
            data.mkdir()
            server = Server(data, workers=2, queue_size=16, sync_timeout_s=300).start()
            try:
                t0 = time.perf_counter()
                r = SCENARIOS[name](server)
                r["seconds"] = time.perf_counter() - t0
            finally:
                server.stop()
        fields = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items())
        print(f"{name:9} {fields}")
        p99 = r.get("steady_p99_ms", r["p99_ms"])
        bad += int(r.get("errors", 0) > 0 or r.get("lost", 0) > 0 or r.get("duplicated", 0) > 0 or p99 > 100)
    print("goal: healthz p99 < 100 ms, no error, nothing lost or duplicated" + ("" if not bad else f" — {bad} missed"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
