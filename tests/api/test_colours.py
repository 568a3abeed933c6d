"""The statuses' colours are one set: the maps' (service/check/statuses.py), the report page's
stylesheet and the 3D viewer's source each draw a status in the same colour."""

import re
from pathlib import Path

from service.check.statuses import STATUS_COLOURS, STATUSES

ROOT = Path(__file__).resolve().parents[2]


def test_the_page_and_the_viewer_draw_each_status_as_the_maps_do():
    css = (ROOT / "api/static/millcert.css").read_text()
    page = dict(re.findall(r"\.s-(\w+) \{ background: (#[0-9a-f]{6}); \}", css))
    js = (ROOT / "web/src/viewer.js").read_text()
    block = js[js.index("const STATUS_COLOURS") : js.index("};", js.index("const STATUS_COLOURS"))]
    viewer = dict(re.findall(r'(\w+): "(#[0-9a-f]{6})"', block))
    assert set(STATUS_COLOURS) == set(STATUSES)
    assert page == STATUS_COLOURS
    assert viewer == STATUS_COLOURS
