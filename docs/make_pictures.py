"""Regenerate the README's pictures: docs/part.png (the render) and docs/report-page.png (the
report page in headless chromium, after a drop-cutter path over the grooves was uploaded
through the web form). Run: python docs/make_pictures.py"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cad import catalog as parts  # noqa: E402
from service.geometry.nominal import nominal_part  # noqa: E402
from service.toolpath.formats.gcode import write_gcode  # noqa: E402
from service.toolpath.generate.drop_zigzag import zigzag  # noqa: E402
from tests.api.test_browser import FLAGS  # noqa: E402
from tests.helpers.server import Server  # noqa: E402


def main() -> None:
    (ROOT / "docs" / "part.png").write_bytes(parts.picture(5.0))
    path = zigzag(nominal_part(), 5.0, 0.5, 0.25, window=(60, 150, 130, 200), reference="tip")
    with tempfile.TemporaryDirectory() as d:
        nc = Path(d) / "grooves-finishing.nc"
        nc.write_text(write_gcode(path))
        data = Path(d) / "data"
        data.mkdir()
        server = Server(data).start()
        try:
            from playwright.sync_api import sync_playwright

            with sync_playwright() as p:
                b = p.chromium.launch(executable_path=shutil.which("chromium"), args=FLAGS)
                page = b.new_page(viewport={"width": 1280, "height": 900})
                page.goto(server.url + "/")
                page.set_input_files("#file", str(nc))
                page.fill("#tool_radius", "5")
                page.fill("#grid_step", "0.2")
                page.click("#check-form button[type=submit]")
                page.wait_for_selector("#verdict", timeout=600_000)
                page.wait_for_function("document.querySelector('#map').complete")
                page.screenshot(path=str(ROOT / "docs" / "report-page.png"), full_page=True)
                b.close()
        finally:
            server.stop()


if __name__ == "__main__":
    main()
