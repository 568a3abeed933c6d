"""Access control on a real server with API tokens made by `millcert token`: every /v1 call
needs a token, a tenant sees only its reports (another's answer 404 on every endpoint), scopes
hold, the web page signs in with a cookie and its forms carry a CSRF token; delete, cancel,
retention, quota, rate and concurrency limits; the open mode refuses a public address."""

import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import httpx
import pytest

from tests.helpers.cli import make_token, millcert
from tests.helpers.faults import long_job, status_of, wait_for
from tests.helpers.http import SMALL, assert_problem, flat_zigzag_gcode
from tests.helpers.processes import end_with_parent, run
from tests.helpers.server import WAIT, csrf_of, free_port

# its module-scoped fixtures are built once: every test of the module on one xdist worker
pytestmark = pytest.mark.xdist_group("secured")


def client(s, token: str | None = None) -> httpx.Client:
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    return httpx.Client(base_url=s.url, timeout=120, headers={**WAIT, **headers})


def test_every_v1_call_needs_a_valid_token(secured):
    s, tok = secured
    with client(s) as c:
        assert c.get("/healthz").status_code == 200 and c.get("/readyz").status_code == 200
        for method, url in [("GET", "/v1/reports"), ("POST", "/v1/reports"), ("GET", "/v1/reports/" + "0" * 32)]:
            r = c.request(method, url, params=SMALL, content=b"G21")
            body = assert_problem(r, 401)
            assert r.headers["www-authenticate"].startswith("Bearer") and "token" in body["detail"]
    with client(s, "mct_not-a-token") as c:
        assert_problem(c.get("/v1/reports"), 401)


def test_a_tenant_sees_only_its_own_reports(secured):
    s, tok = secured
    with client(s, tok["a"]) as a, client(s, tok["b"]) as b, client(s, tok["admin"]) as admin:
        r = a.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())
        assert r.status_code == 201
        rid = r.json()["id"]
        assert rid in {j["id"] for j in a.get("/v1/reports").json()["items"]}
        assert rid not in {j["id"] for j in b.get("/v1/reports").json()["items"]}
        for path in ("", "/points.csv", "/map.png", "/report.html", "/events"):
            assert_problem(b.get(f"/v1/reports/{rid}{path}"), 404)
            assert a.get(f"/v1/reports/{rid}{path}").status_code == 200
        assert_problem(b.post(f"/v1/reports/{rid}/cancel"), 404)
        assert_problem(b.delete(f"/v1/reports/{rid}"), 404)
        assert admin.get(f"/v1/reports/{rid}").status_code == 200  # admin sees every tenant's
        assert a.get(f"/v1/reports/{rid}").status_code == 200  # still there after b's attempts


def test_a_tenant_sees_only_its_own_parts(secured):
    """The same STEP file sent by two tenants is two parts; neither reaches the other's."""
    from tests.helpers.parts import free_form, step_of

    s, tok = secured
    data = step_of(free_form())
    with client(s, tok["a"]) as a, client(s, tok["b"]) as b:
        pa = a.post("/v1/parts", content=data, headers={"content-type": "application/step"}).json()["id"]
        pb = b.post("/v1/parts", content=data, headers={"content-type": "application/step"}).json()["id"]
        assert pa != pb
        assert [p["id"] for p in a.get("/v1/parts").json()["items"]] == [pa]
        for path in ("", "/model.step"):
            assert_problem(b.get(f"/v1/parts/{pa}{path}"), 404)
        assert_problem(b.delete(f"/v1/parts/{pa}"), 404)
        assert a.get(f"/v1/parts/{pa}/model.step").content == data


def test_scopes_hold(secured):
    s, tok = secured
    with client(s, tok["reader"]) as reader:
        assert reader.get("/v1/reports").status_code == 200
        body = assert_problem(reader.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode()), 403)
        assert "submit" in body["detail"]
        assert_problem(reader.post("/v1/toolpaths", json={"technique": "b", "window": [60, 60, 62, 62]}), 403)


def test_delete_and_cancel(secured):
    s, tok = secured
    with client(s, tok["a"]) as a:
        rid = a.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode()).json()["id"]
        folder = s.data_dir / "reports" / rid
        assert folder.is_dir()
        assert a.delete(f"/v1/reports/{rid}").status_code == 204
        assert not folder.exists()
        assert_problem(a.get(f"/v1/reports/{rid}"), 404)
        # a running job cancelled: it ends cancelled, and its worker is free for the next job
        running = long_job(a)
        wait_for(lambda: status_of(a, running) == "running")
        assert "running" in assert_problem(a.get(f"/v1/reports/{running}/junit.xml"), 404)["detail"]
        r = a.post(f"/v1/reports/{running}/cancel")
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
        # a CI gate reading the JUnit of a cancelled check fails: one test case in error
        junit = ET.fromstring(a.get(r.json()["links"]["junit"]).text)
        assert (junit.get("tests"), junit.get("errors")) == ("1", "1")
        assert_problem(a.post(f"/v1/reports/{running}/cancel"), 409)  # once ended, ended
        time.sleep(1)
        assert status_of(a, running) == "cancelled"
        r = a.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())
        assert r.status_code == 201 and r.json()["status"] == "done"


def test_a_tenant_has_its_share_of_the_queue_and_of_the_rate(secured):
    s, tok = secured
    with client(s, tok["b"]) as b, client(s, tok["a"]) as a:
        first, second = long_job(b), long_job(b)
        body = assert_problem(b.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode()), 429)
        assert body["scope"] == "tenant" and b.post("/v1/reports", params=SMALL, content=b"").headers["retry-after"]
        # another tenant is not held up by b's share
        assert a.post("/v1/reports", params={**SMALL, "grid_step": 0.3}, content=flat_zigzag_gcode()).status_code in (
            201,
            202,
        )
        for rid in (first, second):
            assert b.delete(f"/v1/reports/{rid}").status_code == 204


def test_the_rate_limit_answers_429_with_retry_after(tmp_path, servers):
    data = tmp_path / "data"
    token = make_token(data, "burst", "t")
    with servers.new(data, workers=1, rate_per_minute=3) as s:
        with client(s, token) as c:
            codes = [c.post("/v1/reports", params=SMALL, content=b"G21\n").status_code for _ in range(5)]
            assert codes[:3] == [422, 422, 422] and codes[3:] == [429, 429]
            r = c.post("/v1/reports", params=SMALL, content=b"G21\n")
            assert r.json()["scope"] == "rate" and int(r.headers["retry-after"]) >= 1


def test_quota_and_retention(tmp_path, servers):
    data = tmp_path / "data"
    token = make_token(data, "small", "t")
    # a 1 mm report of the part writes 4.8 MB (points.csv 3.1 MB); it reserves 5.0 MB when admitted
    with servers.new(data, workers=1, tenant_quota_bytes=7_000_000, retention_days=4 / 86400) as s:
        with client(s, token) as c:
            first = c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode())
            assert first.status_code == 201
            # the report's files (points.csv is made after) and the next one's reservation are
            # over the quota of this tenant
            wait_for(lambda: c.get(f"/v1/reports/{first.json()['id']}/points.csv").status_code == 200)
            body = assert_problem(c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode()), 507)
            assert "quota" in body["detail"]
            # retention: an ended report older than 4 s is deleted by the dispatcher
            wait_for(lambda: c.get(f"/v1/reports/{first.json()['id']}").status_code == 404, timeout=30)
            assert c.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode()).status_code == 201


def test_the_web_page_signs_in_with_a_cookie_and_its_forms_need_the_csrf_token(secured):
    s, tok = secured
    with httpx.Client(base_url=s.url, timeout=120) as web:
        page = web.get("/")
        assert "Sign in" in page.text and "Check a toolpath" not in page.text
        csrf = web.cookies["millcert_csrf"]
        set_cookie = page.headers["set-cookie"].lower()
        assert "httponly" in set_cookie and "samesite=strict" in set_cookie
        r = web.post("/signin", data={"token": "mct_wrong", "csrf": csrf})
        assert r.status_code == 401
        r = web.post("/signin", data={"token": tok["a"]})  # no CSRF token: refused
        assert r.status_code == 403
        r = web.post("/signin", data={"token": tok["a"], "csrf": csrf}, follow_redirects=False)
        assert r.status_code == 303
        assert "httponly" in r.headers["set-cookie"].lower() and "samesite=strict" in r.headers["set-cookie"].lower()
        page = web.get("/")
        assert "Check a toolpath" in page.text
        assert csrf_of(web) == web.cookies["millcert_csrf"] != csrf  # a new CSRF token with the session
        old, csrf = csrf, csrf_of(web)
        r = web.post("/form", params={"csrf": old}, files={"file": ("p.nc", flat_zigzag_gcode())})
        assert r.status_code == 403  # the token of before the sign-in is no longer the page's
        r = web.post(
            "/form",
            params={"csrf": csrf},
            files={"file": ("p.nc", flat_zigzag_gcode())},
            data={**{k: str(v) for k, v in SMALL.items()}, "csrf": csrf},
            follow_redirects=False,
        )
        assert r.status_code == 303
        rid = r.headers["location"].rsplit("/", 1)[1]
        assert web.get(f"/reports/{rid}").status_code == 200  # at once: the page follows the job
        wait_for(lambda: web.get(f"/v1/reports/{rid}").json()["status"] == "done")
        assert web.get(f"/v1/reports/{rid}/map.png").status_code == 200  # the page's images, by cookie
        # the cookie does not authorise writes to /v1: a cross-site script cannot use it
        assert_problem(web.post("/v1/reports", params=SMALL, content=flat_zigzag_gcode()), 401)
        with client(s, tok["b"]) as b:
            assert_problem(b.get(f"/v1/reports/{rid}"), 404)  # the page's report is tenant a's


def test_the_sign_in_cookie_is_a_server_session_that_sign_out_ends(secured):
    """The cookie holds a session's secret, never the API token; sign-out ends the session on
    the server (a copy of the cookie opens nothing after); a CSRF token the client makes up is
    refused, however it is sent; revoking the token ends its sessions."""
    s, tok = secured
    extra = make_token(s.data_dir, "session", "acme")
    made_up = "x" * 40  # a value of the client's own, in the cookie and in the field alike
    with httpx.Client(base_url=s.url, timeout=120, cookies={"millcert_csrf": made_up}) as forger:
        assert forger.post("/signin", data={"token": extra, "csrf": made_up}).status_code == 403
    with httpx.Client(base_url=s.url, timeout=120) as web:
        web.get("/")
        r = web.post("/signin", data={"token": extra, "csrf": csrf_of(web)}, follow_redirects=False)
        assert r.status_code == 303
        session = web.cookies["millcert_session"]
        assert extra not in r.headers["set-cookie"] and session != extra
        assert "max-age=43200" in r.headers["set-cookie"].lower()  # 12 hours, not 30 days
        copy = dict(web.cookies)
        assert "Check a toolpath" in web.get("/").text
        assert web.post("/signout", data={"csrf": csrf_of(web)}, follow_redirects=False).status_code == 303
    with httpx.Client(base_url=s.url, timeout=120, cookies=copy) as thief:
        page = thief.get("/")
        assert "Sign in" in page.text and "Check a toolpath" not in page.text  # the session is gone
        assert_problem(thief.get("/v1/reports"), 401)
    with httpx.Client(base_url=s.url, timeout=120) as web:
        web.get("/")
        web.post("/signin", data={"token": extra, "csrf": csrf_of(web)})
        assert "Check a toolpath" in web.get("/").text
        token_id = next(
            r for r in millcert("token", "list", data=s.data_dir).stdout.splitlines() if r.endswith(" session")
        ).split()[0]
        assert millcert("token", "revoke", token_id, data=s.data_dir).returncode == 0
        assert "Sign in" in web.get("/").text  # its session ended with it


def test_security_headers_and_no_internals(secured):
    s, tok = secured
    with client(s, tok["a"]) as c:
        for path in ("/", "/healthz", "/v1/reports"):
            r = c.get(path)
            csp = r.headers["content-security-policy"]
            assert "frame-ancestors 'none'" in csp and "script-src 'self'" in csp
            assert r.headers["x-content-type-options"] == "nosniff"
        r = c.post("/v1/reports", params=SMALL, content=b"--x\r\n", headers={"content-type": "multipart/form-data"})
        assert r.status_code == 422 and "Traceback" not in r.text and str(s.data_dir) not in r.text


def _an_address_of_this_host() -> str | None:
    """An IPv4 address of this host other than loopback (hostname -I), or None."""
    out = run(["hostname", "-I"], timeout=10).stdout.split()
    return next((a for a in out if "." in a and not a.startswith("127.")), None)


def test_open_mode_answers_on_loopback_only_whatever_address_the_server_bound(tmp_path):
    """uvicorn itself (not `millcert serve`, which refuses) bound to every address with no token
    made: a request through another address of the host is refused, one through loopback is
    not; once a token exists, that token reaches the service from anywhere."""
    address = _an_address_of_this_host()
    if address is None:
        pytest.skip("this host has no address but loopback")
    data, port = tmp_path / "d", free_port()
    env = {**os.environ, "MILLCERT_DATA_DIR": str(data), "MILLCERT_WORKERS": "1"}
    log = open(tmp_path / "uvicorn.log", "ab")
    proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "api.main:app", "--host", "0.0.0.0", "--port", str(port)],
                            env=env, stdout=log, stderr=subprocess.STDOUT, preexec_fn=end_with_parent)  # fmt: skip
    try:
        wait_for(lambda: _answers(f"http://127.0.0.1:{port}/readyz"), timeout=120)
        outside = f"http://{address}:{port}"
        for path in ("/v1/reports", "/", "/v1/testpart"):
            r = httpx.get(outside + path, timeout=30)
            assert r.status_code == 403 and "loopback" in r.json()["detail"], (path, r.text)
            assert r.headers["x-frame-options"] == "DENY"
        assert httpx.get(f"http://127.0.0.1:{port}/v1/reports", timeout=30).status_code == 200
        secret = make_token(data, "remote", "acme")
        wait_for(lambda: httpx.get(outside + "/v1/reports", timeout=30).status_code == 401, timeout=10)
        r = httpx.get(outside + "/v1/reports", headers={"Authorization": f"Bearer {secret}"}, timeout=30)
        assert r.status_code == 200
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        log.close()


def _answers(url: str) -> bool:
    try:
        return httpx.get(url, timeout=2).status_code == 200
    except httpx.HTTPError:
        return False


def test_open_mode_is_for_loopback_only(tmp_path):
    out = run(
        [sys.executable, "-m", "api.cli", "serve", "--host", "0.0.0.0", "--port", str(free_port())],
        env={**os.environ, "MILLCERT_DATA_DIR": str(tmp_path / "d")},
        timeout=120,
    )
    assert out.returncode == 2 and "without API tokens" in out.stderr and "token create" in out.stderr


def test_tokens_are_listed_without_their_secret_and_revoked(secured):
    s, _ = secured
    secret = make_token(s.data_dir, "temp", "t")
    listing = millcert("token", "list", data=s.data_dir).stdout
    (line,) = [row for row in listing.splitlines() if row.endswith(" temp")]
    assert secret not in listing and "active" in line
    token_id = line.split()[0]
    with client(s, secret) as c:
        assert c.get("/v1/reports").status_code == 200
        assert millcert("token", "revoke", token_id, data=s.data_dir).returncode == 0
        assert_problem(c.get("/v1/reports"), 401)
    listing = millcert("token", "list", data=s.data_dir).stdout
    assert "revoked" in next(row for row in listing.splitlines() if row.endswith(" temp"))
    bad = millcert("token", "create", "--name", "x", "--tenant", "t", "--scopes", "root", data=s.data_dir)
    assert bad.returncode == 2 and "scopes" in bad.stderr
