"""The second round of hardening, each finding reproduced as it was found, against a real
server, with the memory of its whole process tree (the API, its workers and its readers)
watched from outside: hostile programs of a few hundred bytes, tolerances that divided by
zero, an archive of 240 MiB in 300 KB, quotas and rates under concurrent posts through one API
process or two, a report's files asked the moment it is done, damaged plan files, a batch entry
that is a spreadsheet formula."""

import io
import json
import threading
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from tests.helpers.cli import make_token
from tests.helpers.faults import remount, tmpfs, wait_for
from tests.helpers.http import SMALL, assert_problem, flat_zigzag_gcode
from tests.helpers.postgres import postgres_url
from tests.helpers.server import Server, wait_done

MB = 1 << 20
HOSTILE = {
    "G83 Q0.00000001": b"%\nO1\nG21 G90 G17\nG0 X0 Y0 Z10\nG98 G83 X10 Y10 Z-50 R2 Q0.00000001 F100\nG80\nM30\n%\n",
    "Heidenhain Q202=+0.00000001": b"0 BEGIN PGM T MM\n1 TOOL CALL 1 Z S1000\n2 L X0 Y0 Z10 FMAX\n"
    b"3 CYCL DEF 200 DRILLING Q200=+2 Q201=-50 Q206=+150 Q202=+0.00000001 Q210=+0 Q203=+0 Q204=+50 Q211=+0\n"
    b"4 L X10 Y10 FMAX M99\n5 END PGM T MM\n",
    "Sinumerik TURN=999 I1000": b"N10 G71 G90 G17\nN20 G0 X0 Y0 Z0\nN30 G2 X0 Y0 Z-1 I1000 J0 TURN=999 F100\nN40 M30\n",
    "APT CYCLE/DEEP STEP 0.00000001": b"UNITS/MM\nCUTTER/10\nFROM/0,0,10\n"
    b"CYCLE/DRILL,DEEP,STEP,0.00000001,RAPTO,3.0,FEDTO,-50.0,MMPM,250\nGOTO/10,10,0\nCYCLE/OFF\nFINI\n",
}


def tree_rss(pid: int) -> int:
    """The resident memory of a process and all its descendants, bytes (read from /proc)."""
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/status") as f:
                total += next((int(line.split()[1]) * 1024 for line in f if line.startswith("VmRSS:")), 0)
            todo += [int(c) for t in Path(f"/proc/{p}/task").iterdir() for c in (t / "children").read_text().split()]
        except (OSError, ValueError):
            continue
    return total


class Watch:
    """The server tree's peak memory and /healthz's answers, sampled from a thread while the
    block runs."""

    def __init__(self, server: Server):
        self.server, self.peak, self.health = server, 0, []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        with httpx.Client(base_url=self.server.url, timeout=30) as c:
            while not self._stop.is_set():
                self.peak = max(self.peak, tree_rss(self.server.proc.pid))
                t = time.perf_counter()
                ok = c.get("/healthz").status_code == 200
                self.health.append((ok, time.perf_counter() - t))
                time.sleep(0.05)

    def __enter__(self) -> "Watch":
        self.base = tree_rss(self.server.proc.pid)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    @property
    def grew(self) -> int:
        return self.peak - self.base

    def p99(self) -> float:
        times = sorted(t for _, t in self.health)
        return times[int(0.99 * (len(times) - 1))] if times else 0.0


@pytest.mark.parametrize("name", list(HOSTILE))
def test_a_few_hundred_bytes_cannot_exhaust_the_host(server, name):
    """Each of the programs that drove the API process to 20 GB: a 422 at its line, at once,
    the server's whole tree grown by less than 50 MB, /healthz answering throughout."""
    with Watch(server) as w:
        t = time.perf_counter()
        r = httpx.post(server.url + "/v1/reports", params={"tool_radius": 5, "units": "mm"}, content=HOSTILE[name],
                       timeout=120)  # fmt: skip
        took = time.perf_counter() - t
    body = assert_problem(r, 422)
    assert body["limit"] == "points_per_byte" and body["line"] >= 3 and "would make" in body["detail"], body
    assert w.grew < 50 * MB, w.grew
    assert all(ok for ok, _ in w.health)
    print(f"{name}: 422 in {took * 1000:.0f} ms, the tree grew {w.grew / MB:.1f} MB")


def test_a_turn_count_past_its_range_is_refused_at_its_column(server):
    """Sinumerik's TURN= is 0 to 999 full turns: 100,000,000 is a 422 at its column, and no turn
    of it is made (the read stops at once)."""
    program = b"N10 G71 G90 G17\nN20 G0 X0 Y0 Z0\nN30 G2 X0 Y0 I10 J0 TURN=100000000 F100\nN40 M30\n"
    t = time.perf_counter()
    r = httpx.post(server.url + "/v1/reports", params={"tool_radius": 5}, content=program, timeout=60)
    body = assert_problem(r, 422)
    assert time.perf_counter() - t < 10
    first = body["errors"][0]
    assert (first["line"], first["column"]) == (3, program.splitlines()[2].index(b"TURN") + 1), body
    assert "0 to 999" in first["message"] and first["code"] == "arc-turns"


@pytest.mark.parametrize("tol", ["1e-300", "1e-9"])
def test_a_chord_tolerance_below_its_floor_is_a_422_and_the_connection_lives(server, tol):
    arc = b"G21 G90 G17\nG0 X0 Y0 Z0\nG2 X0 Y0 I10000 J0 F100\n"
    with httpx.Client(base_url=server.url, timeout=60) as c:
        body = assert_problem(c.post("/v1/reports", params={**SMALL, "chord_tolerance": tol}, content=arc), 422)
        assert "chord_tolerance" in body["detail"]
        assert c.get("/healthz").status_code == 200  # the same connection: not reset
        # at the floor, the ten-metre arc is refused at once by what it would make, not cut
        t = time.perf_counter()
        body = assert_problem(c.post("/v1/reports", params={**SMALL, "chord_tolerance": 1e-6}, content=arc), 422)
        assert body["limit"] == "points_per_byte" and time.perf_counter() - t < 10


def _zip_of(entries: dict[str, int]) -> bytes:
    """An archive of entries of this many bytes of G-code each, compressed to almost nothing."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as z:
        for name, size in entries.items():
            line = b"G1 X1.000 Y1.000 Z-0.500\n"
            with z.open(name, "w") as f:
                f.write(b"G21 G90 G17\nG0 X0 Y0 Z5\nF1000\n")
                for _ in range(size // (len(line) * 4096)):
                    f.write(line * 4096)
    return buf.getvalue()


def test_an_archive_of_240_mib_in_300_kb_is_read_by_the_readers_not_the_api(tmp_path, servers):
    """Four entries of 60 MiB in a small zip: unpacked, sized and read by a reader process,
    which runs out of its time limit and is replaced; the API's answer is a 422 naming it, its
    memory unmoved, /healthz answering all along."""
    archive = _zip_of({f"{k}.nc": 60 * MB for k in range(4)})
    assert len(archive) < 2 * MB
    with servers.new(tmp_path / "d", workers=1, read_timeout_s=5) as s, Watch(s) as w:
        api_before = tree_rss(s.proc.pid) - sum(tree_rss(p) for p in s.children() + s.children("millcert-reader"))
        r = httpx.post(s.url + "/v1/batches", params=SMALL, content=archive,
                       headers={"content-type": "application/zip"}, timeout=300)  # fmt: skip
        body = assert_problem(r, 422)
        assert body["limit"] == "read_timeout_s" and "5 s" in body["detail"]
        api_after = tree_rss(s.proc.pid) - sum(tree_rss(p) for p in s.children() + s.children("millcert-reader"))
        assert api_after - api_before < 50 * MB
        assert all(ok for ok, _ in w.health) and len(s.children("millcert-reader")) == 2  # replaced
        with s.client() as c:  # the service reads the next file as it read the first
            assert c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode()).status_code == 201
    print(f"healthz p99 {w.p99() * 1000:.0f} ms while the archive was read")


def test_forty_uploads_at_once_leave_healthz_answering(tmp_path, servers):
    """40 uploads of a 500 KB program at the same moment: each answered (a report, or 503 when
    the queue is full), /healthz answering throughout; its p99 is printed (measured in
    bench/load.py, not asserted: the machine is shared)."""
    lines = [f"G1 X{(k % 200) * 0.5:.3f} Y{k // 200 * 0.5:.3f} Z0. F1000." for k in range(20_000)]
    program = ("G21 G90 G17\nG0 X0 Y0 Z5\n" + "\n".join(lines) + "\nM30\n").encode()
    assert 400_000 < len(program) < 600_000
    with servers.new(tmp_path / "d", workers=1, queue_size=8) as s, Watch(s) as w:

        def post(_):
            with httpx.Client(base_url=s.url, timeout=300) as c:
                return c.post("/v1/reports", params={**SMALL, "region": "0,0,50,50"}, content=program).status_code

        with ThreadPoolExecutor(40) as pool:
            codes = list(pool.map(post, range(40)))
    assert set(codes) <= {201, 202, 503} and (201 in codes or 202 in codes), codes
    assert w.health and all(ok for ok, _ in w.health)
    print(
        f"40 uploads of {len(program) // 1000} KB: {codes.count(503)} refused busy; healthz p99 {w.p99() * 1000:.0f} ms"
    )


def test_a_tenants_quota_holds_under_concurrent_posts(tmp_path, servers):
    """Eight posts at the same moment against a quota that holds two reports: two are admitted
    (each reserving the files its report will write), the others are 507 — and once every
    file is made (points.csv too), the tenant stores no more than its quota."""
    quota = 12 * MB  # a 1 mm report of the whole part reserves 5.0 MB and writes 4.8 MB
    with servers.new(tmp_path / "d", workers=1, queue_size=16, tenant_quota_bytes=quota) as s:

        def post(_):
            with httpx.Client(base_url=s.url, timeout=300) as c:
                return c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())

        with ThreadPoolExecutor(8) as pool:
            answers = list(pool.map(post, range(8)))
        codes = sorted(r.status_code for r in answers)
        assert codes.count(507) == 6 and len([c for c in codes if c in (201, 202)]) == 2, codes
        assert all("quota" in r.json()["detail"] for r in answers if r.status_code == 507)
        with s.client() as c:
            for r in answers:
                if r.status_code in (201, 202):
                    rid = r.json()["id"]
                    wait_done(c, f"/v1/reports/{rid}")
                    assert c.get(f"/v1/reports/{rid}/points.csv").status_code == 200
        used = sum(p.stat().st_size for p in (s.data_dir / "reports").rglob("*") if p.is_file())
        assert used <= quota, used


def test_the_rate_and_the_tenants_share_hold_across_two_api_processes(tmp_path, postgres):
    """Two API processes on one PostgreSQL store: a tenant's 3 posts a minute are 3 in all, not
    3 through each; its share of 2 jobs is 2 in all."""
    data = tmp_path / "shared"
    data.mkdir()
    long = {"tool_radius": 5, "grid_step": 0.1}
    with postgres_url(postgres) as url:
        token = make_token(data, "two", "acme", database_url=url)
        env = {"database_url": url, "workers": 1, "rate_per_minute": 3, "tenant_jobs": 2, "sync_max_grid_points": 0}
        with Server(data, **env) as a, Server(data, **env) as b:
            auth = {"Authorization": f"Bearer {token}"}
            ca = httpx.Client(base_url=a.url, headers=auth, timeout=60)
            cb = httpx.Client(base_url=b.url, headers=auth, timeout=60)
            with ca, cb:
                codes = [(ca if k % 2 else cb).post("/v1/reports", params=SMALL, content=b"G21\n").status_code
                         for k in range(6)]  # fmt: skip
                assert codes.count(422) == 3 and codes.count(429) == 3, codes
            other = make_token(data, "share", "bolt", database_url=url)
            auth = {"Authorization": f"Bearer {other}"}
            ca = httpx.Client(base_url=a.url, headers=auth, timeout=60)
            cb = httpx.Client(base_url=b.url, headers=auth, timeout=60)
            with ca, cb:
                first = ca.post("/v1/reports", params=long, content=flat_zigzag_gcode())
                second = cb.post("/v1/reports", params=long, content=flat_zigzag_gcode())
                assert first.status_code == second.status_code == 202
                third = ca.post("/v1/reports", params=long, content=flat_zigzag_gcode())
                fourth = cb.post("/v1/reports", params=long, content=flat_zigzag_gcode())
                assert third.status_code == fourth.status_code == 429, (third.text, fourth.text)
                assert third.json()["scope"] == "tenant"
                for r, c in ((first, ca), (second, cb)):
                    c.post(f"/v1/reports/{r.json()['id']}/cancel")


def test_a_reports_files_asked_the_moment_it_is_done_are_made_never_404(client):
    """A pipeline that polls a report and downloads points.csv the instant it says done: a 200
    every time (the request waits for the check's own task, then has the file made)."""
    for _ in range(3):
        r = client.post("/v1/reports", params={**SMALL, "grid_step": 0.3, "region": "0,0,180,180"},
                        content=flat_zigzag_gcode())  # fmt: skip
        assert r.status_code == 202
        rid = r.json()["id"]
        while client.get(f"/v1/reports/{rid}").json()["status"] != "done":
            pass  # no pause: the download follows the first "done" at once
        got = client.get(f"/v1/reports/{rid}/points.csv")
        assert got.status_code == 200 and got.text.startswith("x,y,"), got.text[:300]


def test_a_reports_file_on_a_read_only_store_is_503_not_404(servers):
    with tmpfs(64) as data:
        with servers.new(data, workers=1, min_free_bytes=1_000_000) as s, s.client() as c:
            r = c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())
            assert r.status_code == 201
            rid = r.json()["id"]
            remount(data, "ro")
            try:
                wait_for(lambda: c.get("/readyz").status_code == 503, timeout=30)
                body = assert_problem(c.get(f"/v1/reports/{rid}/points.csv"), 503)
                assert "read-only" in body["detail"]
            finally:
                remount(data, "rw")
            wait_for(lambda: c.get("/readyz").status_code == 200, timeout=30)
            assert c.get(f"/v1/reports/{rid}/points.csv").status_code == 200


def test_damaged_plan_files_are_410_and_the_reports_plan_list_still_answers(client, server):
    r = client.post("/v1/reports", params={**SMALL, "region": "2,2,12,6"}, content=flat_zigzag_gcode())
    rid = r.json()["id"]
    plans = [client.post(f"/v1/reports/{rid}/probe-plans", json={"spacing": 4.0}).json() for _ in range(3)]
    assert all(p["status"] == "done" for p in plans), plans
    folders = [server.data_dir / "plans" / p["id"] for p in plans]
    program = (folders[0] / "program.dmi").read_bytes()
    (folders[0] / "program.dmi").write_bytes(program[:100] + bytes([program[100] ^ 1]) + program[101:])  # a flipped bit
    assert "damaged" in assert_problem(client.get(plans[0]["links"]["program"]), 410)["detail"]
    (folders[1] / "plan.json").write_bytes((folders[1] / "plan.json").read_bytes()[:50])  # truncated
    assert_problem(client.get(plans[1]["links"]["plan"]), 410)
    (folders[2] / "state.json").write_bytes((folders[2] / "state.json").read_bytes()[:30])
    assert_problem(client.get(f"/v1/probe-plans/{plans[2]['id']}"), 410)
    listing = client.get(f"/v1/reports/{rid}/probe-plans")
    assert listing.status_code == 200 and {p["id"] for p in listing.json()["items"]} >= {plans[0]["id"]}
    assert client.get(f"/reports/{rid}").status_code == 200  # the report's page lists what it can


def test_a_batch_entry_named_as_a_formula_is_text_in_the_summary(client):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr('=HYPERLINK("http://x.test/?leak="&A1,"open").nc', flat_zigzag_gcode())
        z.writestr("+cmd.nc", flat_zigzag_gcode())
        z.writestr("plain.nc", flat_zigzag_gcode())
    r = client.post("/v1/batches", params={**SMALL, "region": "2,2,12,6"}, content=buf.getvalue(),
                    headers={"content-type": "application/zip"})  # fmt: skip
    assert r.status_code == 202
    done = wait_for(lambda: (b := client.get(r.headers["location"]).json())["status"] == "done" and b, timeout=300)
    summary = client.get(done["links"]["summary"]).text
    rows = summary.splitlines()[1:]
    assert any(row.startswith("\"'=HYPERLINK(") for row in rows), summary
    assert any(row.startswith("'+cmd.nc") for row in rows) and any(row.startswith("plain.nc") for row in rows)


@pytest.mark.parametrize(
    "path, body, headers, limit",
    [
        ("/v1/toolpaths", b"{" + b" " * (2 * MB) + b"}", {"content-type": "application/json"}, "max_body_bytes"),
        ("/v1/reports", b"G0 X0\n" * (700_000), {}, "max_upload_bytes"),
    ],
)
def test_a_413_names_the_limit_it_met(server, path, body, headers, limit):
    r = httpx.post(server.url + path, content=body, headers=headers, timeout=60)
    got = assert_problem(r, 413)
    assert got["limit"] == limit and limit in got["detail"], got


def test_json_of_the_problem_of_a_limit_says_where(server):
    r = httpx.post(server.url + "/v1/reports", params={"tool_radius": 5}, content=HOSTILE["G83 Q0.00000001"],
                   timeout=60)  # fmt: skip
    body = json.loads(r.content)
    line = HOSTILE["G83 Q0.00000001"].decode().splitlines()[4]
    assert (body["line"], body["column"]) == (5, line.index("Q") + 1) and body["status"] == 422
