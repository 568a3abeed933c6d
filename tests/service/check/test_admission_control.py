"""The control's semantics through the check's own door (service.check.admission.prepare, what the
API's readers and `millcert check` run): the request's cutter_comp, comp_wear, work_offsets and
ijk reach the reader, a G41 program's radius comes from the tool the request or the post names,
and what the request must add is named in the refusal. And once through the command line."""

import json

import numpy as np
import pytest

from service.check.admission import prepare
from service.check.params import CheckRequest
from service.errors import ParameterError, ParseError
from tests.helpers.cli import millcert

# a Mastercam-style program: control compensation (G42 D1), the contour of a 40 mm square at
# Z 30 (above the test part), in G55
PROGRAM = """%
O0100 (CONTROL COMP)
( T1 | FLAT END MILL - 10 | H1 | D1 | CONTROL COMP | TOOL DIA. - 10. )
N100 G21
N110 G0 G17 G40 G49 G80 G90
N120 T1 M6
N130 G0 G90 G55 X-20. Y-20. S8000 M3
N140 G43 H1 Z40.
N150 G1 Z30. F1000.
N160 G42 D1 X0. Y-20.
N170 Y40.
N180 X40.
N190 Y0.
N200 X-10.
N210 G40 X-20. Y-20.
N220 G0 Z50.
N230 M30
%
"""
G55 = json.dumps({"G55": [80.0, 60.0, 0.0]})


def _left_side(points: np.ndarray) -> float:
    # the square's left side (X 0 of G55 is part X 80), away from the entry and the exit
    side = points[(points[:, 1] > 41) & (points[:, 1] < 101) & (points[:, 0] > 75)]
    return float(side[:, 0].min())


def test_a_g42_program_in_g55_is_compensated_by_its_posts_tool_and_placed_by_the_request():
    path, _ = prepare(PROGRAM.encode(), CheckRequest(work_offsets=G55))
    # G42 going up the left side of the square at X 0 (part X 80): the tool's centre 5 mm inside
    assert _left_side(path.points) == pytest.approx(85.0, abs=1e-9)
    said = " ".join(path.warnings)
    assert "right (G42) by 5 mm, T1's 10 mm diameter (its comment)" in said and "G55 (line 7)" in said
    worn, _ = prepare(PROGRAM.encode(), CheckRequest(work_offsets=G55, comp_wear=-0.02))
    assert _left_side(worn.points) == pytest.approx(84.98, abs=1e-9)
    as_posted, _ = prepare(PROGRAM.encode(), CheckRequest(work_offsets=G55, cutter_comp="wear"))
    assert _left_side(as_posted.points) == pytest.approx(80.0, abs=1e-9)


def test_what_the_request_must_add_is_named():
    with pytest.raises(ParseError) as e:
        prepare(PROGRAM.encode(), CheckRequest())
    assert e.value.issues[0].code == "work-offset" and "work_offsets" in e.value.issues[0].message
    undescribed = PROGRAM.replace("( T1 | FLAT END MILL - 10 | H1 | D1 | CONTROL COMP | TOOL DIA. - 10. )", "")
    with pytest.raises(ParseError) as e:
        prepare(undescribed.encode(), CheckRequest(work_offsets=G55))
    assert e.value.issues[0].code == "compensation-radius" and "tools=" in e.value.issues[0].message
    with pytest.raises(ParameterError):
        CheckRequest(work_offsets='{"G55": [1, 2]}')
    # the request's tool is the program's only tool, and its radius the compensation's
    path, _ = prepare(undescribed.encode(), CheckRequest(work_offsets=G55, tool="flat,8"))
    assert _left_side(path.points) == pytest.approx(84.0, abs=1e-9)


def test_the_command_line_takes_them(tmp_path):
    nc = tmp_path / "square.nc"
    nc.write_text(PROGRAM)
    out = tmp_path / "out"
    run = millcert("check", nc, "--work-offsets", G55, "--comp-wear", "0.01", "--ijk", "start", "--grid-step", "5",
                   "--out", out, data=tmp_path / "d")  # fmt: skip
    assert run.returncode in (0, 1), run.stderr
    report = json.loads((out / "report.json").read_text())
    warnings = " ".join(report.get("warnings") or report["toolpath"]["warnings"])
    assert "by 5.01 mm" in warnings
    refused = millcert("check", nc, "--grid-step", "5", data=tmp_path / "d")
    assert refused.returncode == 2 and "work_offsets" in refused.stderr
