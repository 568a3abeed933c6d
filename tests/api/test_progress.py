"""The commands' progress: a bar in place on a terminal, throttled plain lines in a log, and
a real check's stages reported through it."""

import io

from api.cli import main
from api.progress import Progress
from tests.helpers.http import flat_zigzag_gcode


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_on_a_terminal_one_line_redrawn_and_in_a_log_a_tenth_at_a_time():
    tty = Terminal()
    bar = Progress("a.nc", tty)
    for k in range(101):
        bar(k / 100, f"step {k}")
    bar.close()
    text = tty.getvalue()
    assert text.count("\r") == 101 and text.endswith("\n") and text.count("\n") == 1
    assert "[" + "#" * 30 + "] 100%" in text
    log = io.StringIO()
    bar = Progress("a.nc", log)
    for k in range(101):
        bar(k / 100, f"step {k}")
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and 10 <= len(lines) <= 12 and lines[-1].endswith("step 100")
    quiet = io.StringIO()
    Progress("a.nc", quiet, enabled=False)(0.5, "x")
    assert quiet.getvalue() == ""


def test_a_check_on_the_command_line_tells_its_stages(tmp_path, capsys):
    f = tmp_path / "p.nc"
    f.write_bytes(flat_zigzag_gcode())
    args = ["check", str(f), "--tool-radius", "5", "--grid-step", "0.5", "--region", "4,3,10,5"]
    assert main([*args, "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err
    for stage in ("z-buffer", "projection", "done"):
        assert stage in err
    assert main([*args, "--out", str(tmp_path / "q"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""
