"""What QA files: a report's certificate (PDF) over HTTP and from the command line, read back
by a PDF reader (pypdf): the verdict, the file's name and SHA-256, the part's exact faces'
hash, the band, the per-feature table, the maps page, the report's id; and the command line's
report.html beside its files."""

import hashlib
import re
import sys
from pathlib import Path

from pypdf import PdfReader

from tests.helpers.http import assert_problem, flat_zigzag_gcode
from tests.helpers.processes import run

PARAMS = {"tool_radius": 5, "grid_step": 0.5, "region": "4,3,10,5"}


def read_pdf(path: Path) -> tuple[str, str, dict]:
    pdf = PdfReader(str(path))
    assert len(pdf.pages) == 2
    return pdf.pages[0].extract_text(), pdf.pages[1].extract_text(), dict(pdf.metadata or {})


def test_a_reports_certificate_names_what_was_checked_and_how_it_fared(client, tmp_path):
    program = flat_zigzag_gcode(z=-0.3)  # a gouge of 0.3 mm over the block's top
    named = {"content-disposition": 'attachment; filename="post-v2.nc"'}
    rep = client.post("/v1/reports", params=PARAMS, content=program, headers=named).json()
    r = client.get(rep["links"]["certificate"])
    assert r.status_code == 200 and r.headers["content-type"] == "application/pdf", r.text[:300]
    assert f"millcert-{rep['id']}-certificate.pdf" in r.headers["content-disposition"]
    (tmp_path / "c.pdf").write_bytes(r.content)
    one, two, meta = read_pdf(tmp_path / "c.pdf")
    assert "NOT CERTIFIED" in one and "failing, worst first: block" in one
    assert "post-v2.nc" in one and hashlib.sha256(program).hexdigest() in one
    assert rep["part_faces"] and rep["part_faces"] in one and len(rep["part_faces"]) == 64
    assert "the test part of Thiebaut, Lartigue & Duc (1999), R = 5 mm" in one
    assert "Band [-0.01, 0.02] mm ([−Mt, Mt + hc], Mt = 0.01 mm, hc = 0.01 mm)" in one
    assert "over x 4–10, y 3–5 mm" in one and "ball D10" in one
    assert rep["id"] in one and "by millcert" in one
    block = next(ln for ln in one.splitlines() if ln.startswith("block "))
    f = next(f for f in rep["features"] if f["feature"] == "block")
    assert block.split()[:3] == ["block", "not", "certified"] and f"{f['gouge']:,}" in block.split()
    assert "Worst points" in two and "gouge" in two
    assert meta["/Subject"] == "not_certified: post-v2.nc"
    # asked again: the same file (made once, kept with its checksum)
    assert client.get(rep["links"]["certificate"]).content == r.content
    assert_problem(client.get("/v1/reports/" + "0" * 32 + "/certificate.pdf"), 404)


def test_the_command_line_writes_the_certificate_in_the_report_folder(tmp_path):
    nc = tmp_path / "finish.nc"
    nc.write_bytes(flat_zigzag_gcode())
    out = tmp_path / "report"
    millcert = Path(sys.executable).with_name("millcert")
    r = run([millcert, "check", nc, "--tool-radius", "5", "--grid-step", "1", "--region", "2,2,12,6", "--out", out])
    assert r.returncode == 0, r.stderr
    assert str(out / "certificate.pdf") in r.stdout
    one, _, _ = read_pdf(out / "certificate.pdf")
    assert "CERTIFIED" in one and "NOT CERTIFIED" not in one
    assert "finish.nc" in one and hashlib.sha256(nc.read_bytes()).hexdigest() in one
    # and report.html, the report page without a server: every file it names is beside it
    html = (out / "report.html").read_text()
    assert str(out / "report.html") in r.stdout and 'class="certified">certified<' in html
    assert "What the check assumed" in html and "finish.nc: gcode (detected)" in html
    named = set(re.findall(r'(?:src|href)="([^"#:]+)"', html))
    assert {"map.png", "render.png", "certificate.pdf", "report.json", "points.csv"} <= named
    assert all((out / name).is_file() for name in named), sorted(n for n in named if not (out / n).is_file())
