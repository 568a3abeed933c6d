"""Sanity warnings: a toolpath that does not look like its part is told so in its report's
warnings, before any point is computed (service.check.sanity), with what fixes it; one that
fits its part gets none."""

import pytest

from service.check.admission import prepare
from service.check.params import CheckRequest
from tests.helpers.http import flat_zigzag_gcode


def unitless(text: bytes) -> bytes:
    return text.replace(b"G21", b"").replace(b"G20", b"")


def sane(path) -> list[str]:
    """The sanity warnings among a path's (the reader's own, such as the first move's, left out)."""
    return [w for w in path.warnings if "cutting moves" in w or "every cutting move" in w]


def test_a_path_that_fits_the_part_has_no_warning():
    path, _ = prepare(flat_zigzag_gcode(), CheckRequest(tool_radius=5, grid_step=1))
    assert sane(path) == []
    # a whole-part path read as it was written: none either
    whole = flat_zigzag_gcode(x0=1, x1=199, y0=1, y1=199, s=20)
    assert sane(prepare(whole, CheckRequest(tool_radius=5, grid_step=5))[0]) == []


def test_a_mm_program_read_as_inch_is_far_larger_than_the_part():
    whole = unitless(flat_zigzag_gcode(x0=1, x1=199, y0=1, y1=199, s=20))
    path, _ = prepare(whole, CheckRequest(tool_radius=5, grid_step=5, units="inch"))
    (w,) = sane(path)
    assert "25 times the part's 200.0 × 200.0 mm (read in inch, as the request said)" in w
    assert "give units=mm" in w and path.warnings[0] == w  # first among the warnings


def test_an_inch_program_read_as_mm_is_a_twenty_fifth_of_the_part():
    inches = flat_zigzag_gcode(x0=0.1, x1=7.8, y0=0.1, y1=7.8, s=0.5)  # the block's top, in inch
    path, _ = prepare(unitless(inches), CheckRequest(tool_radius=5, grid_step=1, units="mm"))
    (w,) = sane(path)
    assert "about 1/25 of the part's" in w and "give units=inch" in w
    # the same program read in inch fits
    path, _ = prepare(unitless(inches), CheckRequest(tool_radius=5, grid_step=1, units="inch"))
    assert sane(path) == []


@pytest.mark.parametrize(
    "program, says",
    [
        (flat_zigzag_gcode(z=25.0), "every cutting move stays above the part: the lowest tool tip is at z = 25.000"),
        (flat_zigzag_gcode(z=-45.0), "every cutting move is below the part"),
        (flat_zigzag_gcode(x0=-120, x1=-60), "every cutting move is beside the part in XY (x -120.0 to -60.0"),
    ],
)
def test_a_path_above_below_or_beside_the_part_is_told(program, says):
    path, _ = prepare(program, CheckRequest(tool_radius=5, grid_step=1))
    (w,) = sane(path)
    assert w.startswith(says)


def test_the_centre_reference_is_taken_to_the_tip():
    # the test part's tallest features stand 3R = 15 mm high: ball centres at 20 mm are tips at
    # 15 mm, within its box; tips at 20 mm are above it
    path, _ = prepare(flat_zigzag_gcode(z=20.0), CheckRequest(tool_radius=5, grid_step=1, reference="center"))
    assert sane(path) == []
    path, _ = prepare(flat_zigzag_gcode(z=20.0), CheckRequest(tool_radius=5, grid_step=1))
    assert "the CL reference: tip or centre?" in sane(path)[0]


def test_a_customer_part_placed_away_from_the_program_asks_for_its_origin():
    model = {"id": "a" * 32, "sha256": "0" * 64, "name": "housing", "box": [100, 100, -30, 180, 160, 0],
             "features": ["part"]}  # fmt: skip
    req = CheckRequest(tool_radius=5, grid_step=1, part=model["id"])
    (w,) = sane(prepare(flat_zigzag_gcode(), req, model=model)[0])  # the program's zero at the model's corner
    assert "beside the part in XY" in w and "Give origin=x,y,z" in w
    placed = CheckRequest(tool_radius=5, grid_step=1, part=model["id"], origin="98,98,0")
    assert sane(prepare(flat_zigzag_gcode(), placed, model=model)[0]) == []
