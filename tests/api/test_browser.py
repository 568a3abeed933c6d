"""The web form in a real headless browser (Debian's chromium driven by Playwright): upload a
G-code file, follow the progress, see the verdict and the map."""

import os
import shutil

import pytest

from tests.api.test_http import flat_zigzag_gcode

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
    page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
    assert (tmp_path / "report.png").stat().st_size > 10_000


def test_a_bad_file_shows_its_line_and_column(server, browser, tmp_path):
    bad = tmp_path / "bad.nc"
    bad.write_bytes(b"G21 G90\nG0 X0 Y0 Z5\nG1 X1 A10\n")
    page = browser.new_page()
    page.goto(server.url + "/")
    page.set_input_files("#file", str(bad))
    page.fill("#tool_radius", "5")
    page.click("#check-form button[type=submit]")
    page.wait_for_selector("table")
    text = page.inner_text("body")
    assert "rotary" in text and "3" in text


def test_download_a_reference_toolpath_from_the_page(server, browser, tmp_path):
    page = browser.new_page()
    page.goto(server.url + "/")
    assert "Reference toolpaths" in page.content()
    page.select_option("#tp-technique", "b")
    page.select_option("#tp-format", "apt")
    with page.expect_download(timeout=240_000) as dl:
        page.click("#toolpath-form button[type=submit]")
    out = tmp_path / "b.aptsource"
    dl.value.save_as(out)
    assert dl.value.suggested_filename == "millcert-technique-b-R5.aptsource"
    text = out.read_text()
    assert text.startswith("PARTNO/") and "CUTTER/10.0000,5.0000" in text and text.count("GOTO/") > 10_000


def test_sign_in_with_a_token_then_check_and_sign_out(browser, tmp_path):
    from tests.api.test_access import make_token
    from tests.server import Server

    data = tmp_path / "data"
    token = make_token(data, "browser", "shop")
    s = Server(data, workers=1).start()
    try:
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
    finally:
        s.stop()
