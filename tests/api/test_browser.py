"""The web form in a real headless browser (Debian's chromium driven by Playwright): upload a
G-code file, follow the progress, see the verdict and the map."""

import os
import shutil
import signal

import httpx
import pytest

from tests.helpers.faults import wait_for
from tests.helpers.http import assert_problem, flat_zigzag_gcode

# its module-scoped fixtures are built once: every test of the module on one xdist worker
pytestmark = pytest.mark.xdist_group("secured")

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-quic",
    "--no-first-run",
    "--disable-sync",
]

if not CHROMIUM:
    if os.environ.get("CI"):
        raise RuntimeError("CI must have Debian's chromium (.ci/run installs it)")
    pytest.skip("no chromium on this machine (apt-get install chromium)", allow_module_level=True)


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield b
        b.close()


def test_upload_follow_progress_and_see_the_report(server, browser, tmp_path):
    gcode = tmp_path / "finishing.nc"
    gcode.write_bytes(flat_zigzag_gcode())
    page = browser.new_page(viewport={"width": 1300, "height": 900})
    blocked = []  # the page's own policy must not block anything of the page
    page.on("console", lambda m: blocked.append(m.text) if "Content Security Policy" in m.text else None)
    page.goto(server.url + "/")
    assert "Check a toolpath" in page.content()
    page.set_input_files("#file", str(gcode))
    page.fill("#tool_radius", "5")
    page.fill("#grid_step", "0.2")  # large enough to be a queued job: the page shows progress
    page.click("#check-form button[type=submit]")
    page.wait_for_url("**/reports/*")
    page.wait_for_selector("#verdict", timeout=240_000)  # the page refreshes itself until done
    verdict = page.inner_text("#verdict")
    assert verdict in ("certified", "not certified")
    # no script of the test runs in the page (its policy allows none): the map's laid-out width
    # tells that it loaded (a broken image has no size)
    page.wait_for_selector("#map")
    page.wait_for_load_state("load")
    assert page.locator("#map").bounding_box()["width"] > 500
    header = page.locator("header").bounding_box()
    assert header and header["height"] > 20  # the stylesheet applied
    assert not blocked, blocked
    assert "Per feature" in page.content() and "block" in page.content()
    # every assumption the check made, and where it came from
    assumed = page.inner_text("#assumed")
    assert "finishing.nc: gcode (detected), fanuc G-code" in assumed
    assert "mm (as the file says)" in assumed and "the tool tip (the format's)" in assumed
    assert "ball D10 — the request's tool_radius (a ball)" in assumed
    assert "Mt = 0.01 (the default) mm" in assumed and "step 0.2 mm" in assumed
    assert page.inner_text("#warnings") == "No warnings."  # its first move gives every axis
    # the path covers the block's corner only: the other features were never machined, said so
    # (not listed among the failing ones)
    never = page.inner_text("#never")
    assert "groove.small" in never and "normal.blend" in never
    failing = page.inner_text("p:has-text('Failing features')")
    assert "block" in failing and "groove.small" not in failing  # the block: machined in part, uncut elsewhere
    legend = page.inner_text("#legend")
    assert "gouge: cut below the band" in legend and "uncut: the tool never came there" in legend
    assert page.eval_on_selector("#legend .s-gouge", "e => getComputedStyle(e).backgroundColor") == "rgb(214, 39, 40)"
    page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
    assert (tmp_path / "report.png").stat().st_size > 10_000


def test_a_bad_file_comes_back_with_its_lines_what_was_typed_and_the_field_that_fixes_it(server, browser, tmp_path):
    """A refused file: the form again, every field as typed, the file's problems with their
    line and column above it, and the field that fixes each marked (the file itself when no
    parameter does); fixed, the same form checks it."""
    rotary, unitless = tmp_path / "rotary.nc", tmp_path / "unitless.nc"
    rotary.write_bytes(b"G21 G90\nG0 X0 Y0 Z5\nG1 X1 A10\n")
    unitless.write_bytes(b"G90\nG0 X2 Y2 Z5\nG1 Z-0.5 F300\nG1 X12\nG0 Z5\n")
    page = browser.new_page(viewport={"width": 1200, "height": 1000})
    page.goto(server.url + "/")
    page.set_input_files("#file", str(rotary))
    page.fill("#tool_radius", "5")
    page.click("#check-form button[type=submit]")
    page.wait_for_selector("#form-problem")
    problem = page.inner_text("#form-problem")
    assert "rotary" in problem and "3" in problem and "the file" in problem
    assert page.get_attribute("#file", "class") is None and "invalid" in page.eval_on_selector(
        "#file", "e => e.parentElement.className"
    )

    page.set_input_files("#file", str(unitless))
    page.fill("#grid_step", "0.25")
    page.fill("#region", "0,0,14,4")
    page.select_option("#dialect", "haas")
    with page.expect_response(lambda r: r.url.endswith("/form") or "/form?" in r.url) as sent:
        page.click("#check-form button[type=submit]")
    assert sent.value.status == 422
    page.wait_for_selector("#form-problem")
    assert "G20/G21" in page.inner_text("#form-problem")
    assert page.get_attribute("#form-problem a[href='#units']", "href") == "#units"  # the table's "fixed by"
    assert "invalid" in page.eval_on_selector("#units", "e => e.parentElement.className")
    assert "G20/G21" in page.eval_on_selector("#units", "e => e.parentElement.innerText")
    assert page.input_value("#tool_radius") == "5" and page.input_value("#grid_step") == "0.25"
    assert page.input_value("#region") == "0,0,14,4" and page.input_value("#dialect") == "haas"
    assert "unitless.nc" in page.inner_text("#form-problem")  # to choose again: a browser never refills it
    page.screenshot(path=str(tmp_path / "form-again.png"), full_page=False)

    page.select_option("#units", "mm")
    page.set_input_files("#file", str(unitless))
    page.click("#check-form button[type=submit]")
    page.wait_for_selector("#verdict", timeout=120_000)
    assert "unitless.nc" in page.inner_text("h1")


def test_download_a_reference_toolpath_from_the_page(server, browser, tmp_path):
    page = browser.new_page()
    page.goto(server.url + "/")
    assert "Reference toolpaths" in page.content()
    page.select_option("#tp-technique", "b")
    page.select_option("#tp-format", "apt")
    with page.expect_download(timeout=240_000) as dl:
        # the answer is the download, which may take longer than a click waits for navigation
        page.click("#toolpath-form button[type=submit]", no_wait_after=True)
    out = tmp_path / "b.aptsource"
    dl.value.save_as(out)
    assert dl.value.suggested_filename == "millcert-technique-b-R5.aptsource"
    text = out.read_text()
    assert text.startswith("PARTNO/") and "CUTTER/10.0000,5.0000" in text and text.count("GOTO/") > 10_000


def test_sign_in_with_a_token_then_check_and_sign_out(browser, tmp_path, secured):
    s, tokens = secured
    token = tokens["browser"]
    page = browser.new_page()
    page.goto(s.url + "/")
    assert "Sign in" in page.content() and "Check a toolpath" not in page.content()
    page.fill("#token", "mct_wrong")
    page.click("#signin-form button[type=submit]")
    assert "not valid" in page.inner_text("body")
    page.fill("#token", token)
    page.click("#signin-form button[type=submit]")
    page.wait_for_selector("#check-form")
    gcode = tmp_path / "p.nc"
    gcode.write_bytes(flat_zigzag_gcode())
    page.set_input_files("#file", str(gcode))
    page.fill("#tool_radius", "5")
    page.fill("#grid_step", "1")
    page.fill("#region", "2,2,12,6")
    page.click("#check-form button[type=submit]")
    page.wait_for_selector("#verdict", timeout=240_000)
    assert page.inner_text("#verdict") == "certified"
    assert "the region x 2" in page.inner_text("#coverage")
    page.goto(s.url + "/")
    page.click("form.signout button")
    page.wait_for_selector("#signin-form")


def test_the_3d_view_orbits_and_a_click_shows_the_points_deviation(server, client, browser, tmp_path):
    """The report page's WebGL view (three.js, served by the app) draws the part coloured by e;
    a click on the part shows the e, face and toolpath line of the grid point under it, which
    are the report's own (points.csv); a drag orbits the camera."""
    import csv
    import io

    r = client.post(
        "/v1/reports",
        params={"tool_radius": 5, "grid_step": 0.25, "region": "2,2,12,6"},
        content=flat_zigzag_gcode(z=-0.004),  # in band on the block top
        headers={"content-type": "application/octet-stream"},
    )
    assert r.status_code == 201, r.text
    rid = r.json()["id"]
    rows = list(csv.DictReader(io.StringIO(client.get(f"/v1/reports/{rid}/points.csv").text)))
    page = browser.new_page(viewport={"width": 1300, "height": 1000})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("response", lambda r: errors.append(f"{r.status} {r.url}") if r.status >= 400 else None)
    page.goto(f"{server.url}/reports/{rid}")
    page.wait_for_selector("#viewer[data-state=ready]", timeout=60_000)
    canvas = page.locator("#viewer canvas")
    canvas.scroll_into_view_if_needed()
    box = canvas.bounding_box()
    assert box and box["width"] > 500 and box["height"] > 300
    before = canvas.screenshot()
    # a click on the middle of the view lands on the part
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.wait_for_selector("#viewer .viewer-info dl")
    got = {k: page.inner_text(f'#viewer dd[data-key="{k}"]') for k in ("x,", "e", "status", "face", "toolpath")}
    x, y, _ = (float(t) for t in got["x,"].split(","))
    near = min(rows, key=lambda p: (float(p["x"]) - x) ** 2 + (float(p["y"]) - y) ** 2)
    assert (float(near["x"]), float(near["y"])) == pytest.approx((x, y), abs=1e-3)
    assert float(got["e"]) == pytest.approx(float(near["deviation"]), abs=1e-5)
    assert got["status"] == near["status"] == "in_band"
    assert got["face"] == near["face"] and got["toolpath"] == near["toolpath_line"]
    # drag: the camera orbits, the picture changes; the status colouring changes it again
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] / 2 + 150, box["y"] + box["height"] / 2 + 60, steps=8)
    page.mouse.up()
    orbited = canvas.screenshot()
    page.click('#viewer button[data-mode="status"]')
    by_status = canvas.screenshot()
    assert len({before, orbited, by_status}) == 3
    assert "in band" in page.inner_text("#viewer .viewer-legend")
    assert not errors, errors
    # the library is the app's own file, not a CDN's
    assert client.get("/static/build/viewer.js").status_code == 200


def test_the_measurement_page_shows_the_three_deviations_side_by_side_and_in_3d(server, client, browser):
    """The measurement page: the maps of e_m, e_s and m, and the 3D view with every measured
    point on the part, recoloured by each of the three."""
    from tests.helpers.cmm import measured_dome

    _, plan, _, m, _ = measured_dome(client, field="servo")
    page = browser.new_page(viewport={"width": 1300, "height": 1000})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
    page.goto(f"{server.url}/probe-plans/{plan['id']}/measurements/{m['id']}")
    page.wait_for_selector("#viewer[data-state=ready]", timeout=60_000)
    assert f"{len(m['report']['points'])} measured points" in page.inner_text("#viewer .viewer-info")
    page.wait_for_load_state("load")
    assert page.locator("#maps").bounding_box()["width"] > 800  # the maps PNG loaded
    canvas = page.locator("#viewer canvas")
    canvas.scroll_into_view_if_needed()
    shots = []
    for key in ("machine_error", "e_measured", "e_simulated"):
        page.click(f'#viewer button[data-points="{key}"]')
        shots.append(canvas.screenshot())
    assert len(set(shots)) == 3
    assert "m = e_m" in page.inner_text("#viewer .viewer-legend") or "e_s" in page.inner_text("#viewer .viewer-legend")
    assert not errors, errors


def test_add_a_part_from_the_page_and_check_against_it(server, browser, tmp_path):
    """The page's part form: the STEP file described and listed, chosen in the check form at
    once; the report is against its faces and features."""
    from cad.occ import faces, surface_kind
    from service.check.certify import customer_model
    from service.geometry.nominal import customer_nominal
    from tests.helpers.parts import free_form, labelled_step
    from tests.helpers.toolpaths import drop_path, gcode_of

    step = tmp_path / "block.step"
    block = free_form()
    top = next(k for k, f in enumerate(faces(block.val().wrapped)) if surface_kind(f) == "bspline")
    step.write_bytes(labelled_step(block, {top: "dome:top"}))
    model = customer_model(step)
    program = tmp_path / "finish.nc"
    program.write_bytes(gcode_of(drop_path(customer_nominal(model.file, model.doc["sha256"]), 3.0)))
    page = browser.new_page(viewport={"width": 1300, "height": 900})
    page.goto(server.url + "/")
    page.set_input_files("#part-file", str(step))
    page.click("#part-form button[type=submit]")
    page.wait_for_url("**/?part=*")
    assert "block.step" in page.inner_text("#parts") and "dome" in page.inner_text("#parts")
    chosen = page.input_value("#part")
    assert len(chosen) == 32  # the new part, chosen for the next check
    page.set_input_files("#file", str(program))
    page.fill("#tool_radius", "3")
    page.click("#check-form button[type=submit]")
    page.wait_for_url("**/reports/*")
    page.wait_for_selector("#verdict", timeout=240_000)
    assert "your part block.step" in page.inner_text("#against")  # the part it was against
    assert "dome" in page.content()  # its features
    page.screenshot(path=str(tmp_path / "part-report.png"), full_page=True)


def test_a_cold_start_answers_at_once_and_says_what_it_prepares(servers, browser, tmp_path):
    """The workers of a new server held (SIGSTOP) while they prepare: the page answers anyway,
    says what they are doing as /readyz does, and once they run on, it reloads itself with the
    test part's feature map."""
    s = servers.new(tmp_path / "cold", workers=1).start(until="/healthz")
    try:
        workers = wait_for(s.children, timeout=60, every=0.02)
        for pid in workers:
            os.kill(pid, signal.SIGSTOP)
        try:
            r = httpx.get(s.url + "/readyz", timeout=10)
            assert r.status_code == 503, "the worker was ready before it was held: nothing to see"
            preparing = r.json()["preparing"]
            assert preparing and r.json()["detail"].startswith("preparing: "), r.text
            blocked = []
            page = browser.new_page(viewport={"width": 1300, "height": 900})
            page.on("console", lambda m: blocked.append(m.text) if "Content Security Policy" in m.text else None)
            page.goto(s.url + "/", timeout=30_000)  # not waiting for a worker
            banner = page.inner_text("#preparing")
            assert "Starting up" in banner and preparing[0]["stage"] in banner, banner
            assert "appears once the part is built" in page.inner_text("body")
            page.screenshot(path=str(tmp_path / "cold.png"), full_page=True)
        finally:
            for pid in workers:
                os.kill(pid, signal.SIGCONT)
        page.wait_for_selector("text=normal.butterfly", timeout=180_000)  # reloaded by itself
        assert page.locator("#preparing").count() == 0
        assert not blocked, blocked
    finally:
        s.stop()


@pytest.mark.parametrize(
    "path, shows",
    [("/docs", ".opblock-summary-path"), ("/redoc", "h2:has-text('Check a toolpath against the test part')")],
)
def test_the_api_docs_render_offline_under_the_pages_policy(server, browser, tmp_path, path, shows):
    """Swagger UI and ReDoc from the app itself: nothing the page loads comes from elsewhere,
    no script fails, and the operations are listed. (ReDoc's footer asks for its logo from its
    CDN, hard-coded: the policy refuses it, and ReDoc then shows no logo.)"""
    page = browser.new_page(viewport={"width": 1300, "height": 900})
    elsewhere, complaints = [], []
    page.on("requestfinished", lambda r: None if r.url.startswith((server.url, "blob:")) else elsewhere.append(r.url))
    page.on("pageerror", lambda e: complaints.append(str(e)))
    page.on(
        "console",
        lambda m: (
            None
            if m.type != "error" or "cdn.redoc.ly/redoc/logo-mini.svg' violates" in m.text
            else complaints.append(m.text)
        ),
    )
    page.goto(server.url + path)
    page.wait_for_selector(shows, timeout=60_000)
    text = page.inner_text("body")
    assert "Check a toolpath against the test part" in text and "/v1/testpart" in text
    page.screenshot(path=str(tmp_path / "docs.png"))
    assert not elsewhere, elsewhere
    assert not complaints, complaints


def test_compare_two_runs_over_http_and_on_the_page(server, client, browser, tmp_path):
    """Post v1 and a v2 that goes 0.3 mm too deep: the comparison over HTTP (JSON, the map),
    then from b's report page ("compare with") to the comparison's page; another grid step is
    refused with what differs."""
    params = {"tool_radius": 5, "grid_step": 0.5, "region": "4,3,10,5"}

    def post(name: str, program: bytes, **extra) -> dict:
        named = {"content-disposition": f'attachment; filename="{name}"'}
        r = client.post("/v1/reports", params={**params, **extra}, content=program, headers=named)
        assert r.status_code == 201, r.text
        return r.json()

    v1, v2 = post("post-v1.nc", flat_zigzag_gcode()), post("post-v2.nc", flat_zigzag_gcode(z=-0.3))
    r = client.get(f"/v1/reports/{v1['id']}/compare/{v2['id']}", params={"threshold": 0.01})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert (doc["a"]["verdict"], doc["b"]["verdict"]) == ("certified", "not_certified") and doc["verdict_changed"]
    assert doc["a"]["filename"] == "post-v1.nc" and doc["points"]["worse"] > 0 and doc["threshold"] == 0.01
    assert doc["status_changes"][0]["b"]["status"] == "gouge"
    png = client.get(doc["links"]["map"])
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    coarse = post("coarse.nc", flat_zigzag_gcode(), grid_step=1)
    problem = assert_problem(client.get(f"/v1/reports/{v1['id']}/compare/{coarse['id']}"), 422)
    assert "the grids differ" in problem["detail"] and problem["parameter"] == "b"
    assert_problem(client.get(f"/v1/reports/{v1['id']}/compare/{'0' * 32}"), 404)

    page = browser.new_page(viewport={"width": 1300, "height": 900})
    page.goto(server.url + f"/reports/{v2['id']}")
    page.select_option("#with", v1["id"])
    page.click("#compare-form button[type=submit]")
    page.wait_for_selector("#changes", timeout=120_000)
    text = page.inner_text("body")
    assert "post-v2.nc" in text and "post-v1.nc" in text and "The verdict changed" in text
    # from v2's page, v1 is b: what v2 gouged is in band in it, better
    assert "gouge → in_band" in page.inner_text("#transitions") and "0 better" not in page.inner_text("#changes")
    page.wait_for_load_state("load")
    assert page.locator("#compare-map").bounding_box()["width"] > 500
    page.screenshot(path=str(tmp_path / "compare.png"), full_page=True)


def test_the_command_lines_report_html_opens_from_its_folder(browser, tmp_path):
    """report.html of `millcert check --out`, opened as a file: its pictures load from the
    folder beside it, its stylesheet is inside, no script is needed."""
    from tests.helpers.cli import millcert

    nc = tmp_path / "finish.nc"
    nc.write_bytes(flat_zigzag_gcode(z=-0.3))
    out = tmp_path / "report"
    r = millcert("check", nc, "--tool-radius", "5", "--grid-step", "1", "--region", "2,2,12,6", "--out", out)
    assert r.returncode == 1, r.stderr
    page = browser.new_page(viewport={"width": 1200, "height": 1000})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto((out / "report.html").as_uri())
    page.wait_for_load_state("load")
    assert page.inner_text("#verdict") == "not certified"
    for img in ("#map", "#render", "#render-features"):
        assert page.eval_on_selector(img, "e => e.naturalWidth") > 100, img
    assert page.eval_on_selector("#legend .s-gouge", "e => getComputedStyle(e).backgroundColor") == "rgb(214, 39, 40)"
    assert not errors, errors
    page.screenshot(path=str(tmp_path / "folder.png"), full_page=True)
