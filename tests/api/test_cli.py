"""The `millcert` command line: the installed program itself once, as a user runs it (a
subprocess: its entry point, its exit codes, its output), then its commands in-process
(tests.helpers.cli), where a new interpreter would prove nothing more."""

import json
import sys
from pathlib import Path

from tests.helpers.cli import millcert
from tests.helpers.http import flat_zigzag_gcode
from tests.helpers.processes import run

PROGRAM = Path(sys.executable).with_name("millcert")  # the console script pyproject.toml installs


def test_the_installed_program_checks_a_file_and_says_its_verdict(tmp_path):
    nc = tmp_path / "finish.nc"
    nc.write_bytes(flat_zigzag_gcode())
    out = tmp_path / "report"
    r = run([PROGRAM, "check", nc, "--tool-radius", "5", "--grid-step", "1", "--region", "2,2,12,6", "--out", out])
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("verdict: certified")
    assert json.loads((out / "report.json").read_text())["verdict"] == "certified"
    bad = tmp_path / "bad.nc"
    bad.write_bytes(b"G21 G90\nG0 X0 Y0 Z5\nG1 X1 Y F100\n")
    r = run([PROGRAM, "check", bad, "--tool-radius", "5", "--out", tmp_path / "b"])
    assert r.returncode == 2 and f"{bad}:3:" in r.stderr


def test_cli_build_writes_the_files(tmp_path):
    r = millcert("build", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ("model.step", "surfaces.step", "model.stl", "features.json", "part.png"):
        assert (tmp_path / name).stat().st_size > 1000
    assert (tmp_path / "part.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_build_rejects_a_wrong_radius(tmp_path):
    r = millcert("build", "--tool-radius", "-1", "--out", tmp_path)
    assert r.returncode == 2 and "tool_radius" in r.stderr
