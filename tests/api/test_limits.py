"""Limits on every path, against the suite's real server (upload limit 2 MB): bodies stop at
their limit whatever their framing, without the server's memory growing; slow clients are cut
off; numbers too large for a float, a tool from the file past the parameter's bound and work
past the cost limit answer 422 with the field; damaged stored files are seen, not served; a
toolpath that cuts nothing is not certified, and a region or features certify part of the
part on purpose."""

import socket
import time

import httpx
import pytest

from tests.helpers.faults import wait_for
from tests.helpers.http import SMALL, assert_problem, flat_zigzag_gcode
from tests.helpers.server import csrf_of

MB = 1 << 20


def rss(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmRSS:"))


def chunks(total: int, piece: bytes = b"G0 X0 Y0 Z5\n" * 4096):
    sent = 0
    while sent < total:
        yield piece
        sent += len(piece)


def multipart_chunks(total: int):
    yield b'--xx\r\nContent-Disposition: form-data; name="file"; filename="big.nc"\r\n\r\nG21\n'
    yield from chunks(total)
    yield b"\r\n--xx--\r\n"


@pytest.mark.parametrize(
    "path, headers, body",
    [
        ("/v1/reports", {}, lambda: chunks(60 * MB)),
        ("/v1/reports", {"content-type": "multipart/form-data; boundary=xx"}, lambda: multipart_chunks(60 * MB)),
        ("/toolpath-form", {"content-type": "application/x-www-form-urlencoded"}, lambda: chunks(20 * MB)),
        ("/v1/toolpaths", {"content-type": "application/json"}, lambda: chunks(20 * MB)),
        ("/signin", {"content-type": "application/x-www-form-urlencoded"}, lambda: chunks(20 * MB)),
    ],
)
def test_a_chunked_body_stops_at_its_limit(server, path, headers, body):
    before = rss(server.proc.pid)
    r = httpx.post(server.url + path, params=SMALL, headers=headers, content=body(), timeout=120)
    assert r.status_code == 413, (r.status_code, r.text[:300])
    assert r.headers["content-type"].startswith("application/problem+json") and "limit" in r.json()["detail"]
    assert rss(server.proc.pid) - before < 40 * MB  # the body was not read whole


def test_a_form_post_without_its_csrf_token_is_refused_before_its_body_is_read(server):
    """Eight anonymous 60 MiB posts of the web form: each a 403 at once, none of them read (the
    CSRF token is in the form's address, checked before the body); with the page's token, the
    same post meets the upload limit."""
    before = rss(server.proc.pid)
    multipart = {"content-type": "multipart/form-data; boundary=xx"}
    for _ in range(8):
        r = httpx.post(server.url + "/form", headers=multipart, content=multipart_chunks(60 * MB), timeout=120)
        assert r.status_code == 403 and "CSRF" in r.text
    assert rss(server.proc.pid) - before < 40 * MB
    with server.client() as web:
        csrf = csrf_of(web)
        r = web.post("/form", params={"csrf": csrf}, headers=multipart, content=multipart_chunks(60 * MB))
        assert r.status_code == 413 and "max_upload_bytes" in r.text
    assert rss(server.proc.pid) - before < 40 * MB


@pytest.mark.parametrize("path", ["/v1/toolpaths", "/toolpath-form", "/signin"])
def test_a_declared_body_over_the_small_limit_is_413_unread(server, path):
    r = httpx.post(server.url + path, content=b"{" + b" " * (2 * MB) + b"}", timeout=60)
    assert_problem(r, 413)


def test_an_invalid_content_length_is_a_problem(server):
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:
        s.sendall(b"POST /v1/reports HTTP/1.1\r\nHost: x\r\nContent-Length: abc\r\n\r\n")
        answer = b"".join(iter(lambda: s.recv(4096), b"")).decode()  # until the server closes
    head, _, body = answer.partition("\r\n\r\n")
    assert head.startswith("HTTP/1.1 400") and "application/problem+json" in head
    assert '"status": 400' in body


def test_slow_headers_and_a_silent_body_are_cut_off(tmp_path, servers):
    with servers.new(tmp_path / "d", workers=1, header_timeout_s=1, idle_timeout_s=1) as s:
        with socket.create_connection(("127.0.0.1", s.port), timeout=20) as c:
            t = time.time()
            try:
                for ch in b"GET /healthz HTTP/1.1\r\nHost: x\r\n":  # a trickle never completes the headers
                    c.sendall(bytes([ch]))
                    time.sleep(0.1)
            except (BrokenPipeError, ConnectionResetError):
                pass  # cut off: the answer is waiting
            answer = c.recv(4096).decode()
        assert time.time() - t < 10
        assert answer.startswith("HTTP/1.1 408") and "headers" in answer
        with socket.create_connection(("127.0.0.1", s.port), timeout=20) as c:
            c.sendall(b"POST /v1/reports?tool_radius=5 HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\nG21\n")
            answer = b"".join(iter(lambda: c.recv(4096), b"")).decode()  # ...and then nothing
        assert answer.startswith("HTTP/1.1 408") and "silent" in answer
        # the protocol's own answers carry the headers of every answer, as a raw 400 does
        assert (
            "content-security-policy: default-src 'none'" in answer.lower()
            and "x-frame-options: deny" in answer.lower()
        )
        with socket.create_connection(("127.0.0.1", s.port), timeout=20) as c:
            c.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nContent-Length: nine\r\n\r\n")
            answer = b"".join(iter(lambda: c.recv(4096), b"")).decode()
        assert answer.startswith("HTTP/1.1 400") and "x-content-type-options: nosniff" in answer.lower()
        assert httpx.get(s.url + "/healthz").status_code == 200


@pytest.mark.parametrize(
    "body, params, field",
    [
        ('{"units":"mm","reference":"tip","points":[[0,0,0],[1' + "0" * 400 + ",0,0]]}", SMALL, "json-point"),
        ('{"units":"mm","reference":"tip","tool_radius":1' + "0" * 400 + ',"points":[[0,0,0],[1,0,0]]}', {}, "radius"),
        ('{"units":"mm","reference":"tip","tool_radius":1e300,"points":[[0,0,0],[1,0,0]]}', {}, "tool_radius"),
        ("PARTNO/X\nUNITS/MM\nCUTTER/300\nGOTO/0,0,0\nGOTO/10,0,0\nFINI\n", {}, "tool_radius"),
    ],
)
def test_numbers_past_their_bounds_are_422_with_the_field(client, body, params, field):
    r = client.post("/v1/reports", params={"part_tool_radius": 5, **params}, content=body.encode())
    body = assert_problem(r, 422)
    assert field in r.text and "error_id" not in body


def test_work_past_the_cost_limit_is_refused_before_it_is_queued(client):
    pts = ",".join(f"[{(i % 2000) * 0.1:.1f},{i // 2000},0]" for i in range(50_000))
    doc = '{"units":"mm","reference":"tip","tool_radius":100,"points":[' + pts + "]}"
    t = time.time()
    r = client.post("/v1/reports", params={"part_tool_radius": 5, "grid_step": 0.1}, content=doc.encode())
    body = assert_problem(r, 422)
    assert body["limit"] == "max_cost" and "grid_step" in body["detail"] and "larger" in body["detail"]
    assert time.time() - t < 60  # answered, not computed (the old way ran to the 900 s timeout)


def test_a_toolpath_that_cuts_nothing_is_not_certified(client):
    r = client.post("/v1/reports", params=SMALL, content=b"G21 G90\nG0 X10 Y10 Z50\nG1 X20 F100\n")
    rep = r.json()
    assert r.status_code == 201 and rep["verdict"] == "not_certified"
    assert rep["coverage"]["evaluated"] == 0 and rep["coverage"]["uncut"] == rep["coverage"]["points"] > 0


def test_a_region_certifies_the_part_it_covers_and_says_so(client):
    cut = flat_zigzag_gcode(x0=0, x1=8, y0=0, y1=8, s=0.5)  # the block top at the origin, clear of features
    whole = client.post("/v1/reports", params={**SMALL, "grid_step": 0.5}, content=cut).json()
    assert whole["verdict"] == "not_certified" and whole["summary"]["gouge"] == 0  # the rest is uncut
    part = client.post("/v1/reports", params={**SMALL, "grid_step": 0.5, "region": "2,2,6,6"}, content=cut)
    rep = part.json()
    assert part.status_code == 201 and rep["verdict"] == "certified", rep["failing"]
    assert rep["coverage"]["region"] == [2, 2, 6, 6] and rep["coverage"]["uncut"] == 0
    assert rep["coverage"]["share_evaluated"] == 1.0
    r = client.post("/v1/reports", params={**SMALL, "region": "1,2,3"}, content=cut)
    assert assert_problem(r, 422)["parameter"] == "region"


def test_features_certify_those_features_only(client):
    cut = flat_zigzag_gcode(x0=0, x1=40, y0=0, y1=20, s=0.5)
    r = client.post("/v1/reports", params={**SMALL, "features": "normal.blend"}, content=cut)
    rep = r.json()
    assert r.status_code == 201 and rep["coverage"]["features"] == ["normal.blend"]
    others = [f for f in rep["features"] if f["feature"] != "normal.blend"]
    assert all(f["verdict"] == "not_checked" and f["evaluated"] == 0 for f in others)
    assert rep["verdict"] == "not_certified"  # the dome was not machined by this path
    r = client.post("/v1/reports", params={**SMALL, "features": "block,nonsense"}, content=cut)
    assert "nonsense" in assert_problem(r, 422)["detail"]


@pytest.mark.parametrize("name", ["report.json", "points.csv", "map.png"])
def test_a_damaged_stored_file_is_seen_not_served(client, server, name):
    r = client.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())
    rid = r.json()["id"]
    files = {"report.json": "", "points.csv": "/points.csv", "map.png": "/map.png"}
    url = f"/v1/reports/{rid}{files[name]}"
    assert client.get(url).status_code == 200  # made and served whole first
    stored = server.data_dir / "reports" / rid / name
    stored.write_bytes(stored.read_bytes()[:100])  # truncated on disk
    body = assert_problem(client.get(url), 410)
    assert body["title"] == "Stored report damaged" and name in body["detail"]
    job = client.get(f"/v1/reports/{rid}").json()
    listed = next(j for j in client.get("/v1/reports", params={"limit": 500}).json()["items"] if j["id"] == rid)
    assert job["status"] == listed["status"] == "damaged"


def test_the_web_form_takes_a_region(client):
    csrf = csrf_of(client)
    r = client.post(
        "/form",
        params={"csrf": csrf},
        files={"file": ("p.nc", flat_zigzag_gcode(x0=0, x1=8, y0=0, y1=8))},
        data={**{k: str(v) for k, v in SMALL.items()}, "region": "2,2,6,6", "csrf": csrf},
        follow_redirects=True,
    )
    assert r.status_code == 200  # the report's page at once, refreshing itself while the job runs
    rid = str(r.url).rsplit("/", 1)[1]
    wait_for(lambda: client.get(f"/v1/reports/{rid}").json()["status"] == "done")
    r = client.get(f"/reports/{rid}")
    assert 'class="certified">certified<' in r.text
    assert "the region x 2" in r.text and "0 left uncut" not in r.text


def test_past_the_connection_cap_a_request_is_a_503_problem(tmp_path, servers):
    s = servers.new(tmp_path / "d", workers=1, max_connections=16).start()
    held = []
    try:
        for _ in range(20):  # idle connections, as slow or stuck clients hold them
            held.append(socket.create_connection(("127.0.0.1", s.port), timeout=10))
        time.sleep(0.5)
        r = httpx.get(s.url + "/healthz", timeout=10)
        assert r.status_code == 503 and r.headers["retry-after"] == "5"
        assert r.json()["scope"] == "connections" and "frame-ancestors 'none'" in r.headers["content-security-policy"]
        for c in held:
            c.close()
        held.clear()
        time.sleep(0.5)
        assert httpx.get(s.url + "/healthz", timeout=10).status_code == 200
    finally:
        for c in held:
            c.close()
        s.stop()
