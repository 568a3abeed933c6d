"""Load run on loopback: 20 concurrent clients post small toolpaths for 60 s to a real server
(started here, its own data folder), then every accepted report is fetched back. Prints
throughput, p50/p99 latency, the count of errors and of lost reports (goal: none)."""

from __future__ import annotations

import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tests.api.test_http import flat_zigzag_gcode  # noqa: E402
from tests.server import Server  # noqa: E402

CLIENTS = 20
SECONDS = 60.0


def main(clients: int = CLIENTS, seconds: float = SECONDS) -> int:
    with tempfile.TemporaryDirectory() as d:
        data = Path(d) / "data"
        data.mkdir()
        server = Server(data, workers=2, queue_size=4 * clients).start()
        try:
            return _run(server, clients, seconds)
        finally:
            server.stop()


def _run(server: Server, clients: int, seconds: float) -> int:
    bodies = [flat_zigzag_gcode(2 + k, 12 + k, 2, 6) for k in range(clients)]
    latencies, errors, ids = [], [], []
    lock = threading.Lock()
    stop = time.time() + seconds

    def client(k: int) -> None:
        with httpx.Client(base_url=server.url, timeout=120) as c:
            while time.time() < stop:
                t = time.perf_counter()
                try:
                    r = c.post("/v1/reports", params={"tool_radius": 5, "grid_step": 1}, content=bodies[k])
                except httpx.HTTPError as exc:
                    with lock:
                        errors.append(repr(exc))
                    continue
                dt = time.perf_counter() - t
                with lock:
                    if r.status_code in (201, 202):
                        latencies.append(dt)
                        ids.append(r.json()["id"])
                    else:
                        errors.append(f"{r.status_code} {r.text[:120]}")

    t0 = time.perf_counter()
    threads = [threading.Thread(target=client, args=(k,)) for k in range(clients)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    wall = time.perf_counter() - t0
    lost = 0
    with httpx.Client(base_url=server.url, timeout=60) as c:
        for rid in ids:
            deadline = time.time() + 300
            while True:
                r = c.get(f"/v1/reports/{rid}")
                if r.status_code != 200:
                    lost += 1
                    break
                if r.json()["status"] in ("done", "failed"):
                    lost += r.json()["status"] != "done"
                    break
                if time.time() > deadline:
                    lost += 1
                    break
                time.sleep(0.2)
    lat = sorted(latencies)
    p = lambda q: lat[min(len(lat) - 1, int(q * len(lat)))] if lat else float("nan")
    print(
        f"{clients} clients for {seconds:.0f} s on loopback, 2 workers: {len(ids)} reports in {wall:.1f} s "
        f"= {len(ids) / wall:.2f} reports/s"
    )
    print(
        f"latency p50 {p(0.5):.2f} s, p99 {p(0.99):.2f} s, mean {statistics.fmean(lat) if lat else float('nan'):.2f} s"
    )
    print(f"errors: {len(errors)}; lost reports: {lost} (goal: 0 and 0)")
    for e in errors[:5]:
        print("  ", e)
    return 0 if not errors and not lost else 1


if __name__ == "__main__":
    sys.exit(main(*(float(a) if i else int(a) for i, a in enumerate(sys.argv[1:]))))
