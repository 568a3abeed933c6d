"""Two runs compared (service.check.compare, through `millcert check` and `millcert compare`
in-process): a path lowered by 0.3 mm moves every point of the block's top it machines by
exactly −0.3 mm; regions that differ share exactly the points both grids have (a set of
coordinates is the slow twin); another part or another step is refused with what differs."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from service.check.compare import compare
from service.errors import ParameterError
from tests.helpers.cli import millcert
from tests.helpers.http import flat_zigzag_gcode


def checked(tmp_path, name: str, program: bytes, *options: str):
    nc = tmp_path / f"{name}.nc"
    nc.write_bytes(program)
    out = tmp_path / name
    r = millcert("check", nc, "--tool-radius", "5", "--out", out, *options)
    assert r.returncode in (0, 1), r.stderr
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("runs")
    common = ("--grid-step", "0.5", "--region", "4,3,10,5")
    return {
        "v1": checked(tmp, "v1", flat_zigzag_gcode(), *common),
        "v2": checked(tmp, "v2", flat_zigzag_gcode(z=-0.3), *common),
        "wider": checked(tmp, "wider", flat_zigzag_gcode(), "--grid-step", "0.5", "--region", "6,3,16,9"),
        "coarse": checked(tmp, "coarse", flat_zigzag_gcode(), "--grid-step", "1", "--region", "4,3,10,5"),
        "other part": checked(tmp, "other", flat_zigzag_gcode(), *common, "--part-tool-radius", "4"),
        "tmp": tmp,
    }


def test_a_path_lowered_by_0_3_mm_moves_the_points_it_machines_by_exactly_that(runs):
    doc = compare(runs["v1"], runs["v2"], {"id": "a"}, {"id": "b"}, 0.001, runs["tmp"] / "map.png")
    a = pq.read_table(runs["v1"] / "points.parquet").to_pydict()
    b = pq.read_table(runs["v2"] / "points.parquet").to_pydict()
    assert a["x"] == b["x"] and a["y"] == b["y"]  # the same grid, in the same order
    ea, eb = np.array(a["deviation"], float), np.array(b["deviation"], float)
    both = np.isfinite(ea) & np.isfinite(eb)
    on_top = both & (np.array(a["face"]) == "block:top") & (np.array(b["status"]) != "uncut")
    moved = eb[on_top] - ea[on_top]
    # where the ball's bottom machines the flat top, the surface is 0.3 mm lower exactly
    flat = np.abs(ea[on_top]) < 1e-9
    assert flat.sum() > 50 and np.allclose(moved[flat], -0.3, atol=1e-9)
    n = doc["points"]
    assert n["compared"] == len(a["x"]) and n["only_a"] == n["only_b"] == 0
    changed = (np.array(a["status"]) != np.array(b["status"])) | (np.abs(np.nan_to_num(eb - ea)) > 0.001)
    assert n["changed"] == int(changed.sum())
    in_band_a = int(((np.array(a["status"]) == "in_band") & (np.array(b["status"]) == "gouge")).sum())
    assert doc["transitions"]["in_band->gouge"] == in_band_a and n["worse"] >= in_band_a
    assert doc["a"]["verdict"] == "certified" and doc["b"]["verdict"] == "not_certified" and doc["verdict_changed"]
    block = next(f for f in doc["features"] if f["feature"] == "block")
    assert (block["a"], block["b"]) == ("certified", "not_certified") and block["worse_points"] == n["worse"]
    worst = doc["status_changes"][0]
    assert (worst["a"]["status"], worst["b"]["status"]) == ("in_band", "gouge")
    assert worst["b"]["toolpath_line"] > 0 and worst["delta"] == pytest.approx(-0.3, abs=1e-9)
    assert abs(doc["largest_changes"][0]["delta"]) == pytest.approx(n["largest_delta"])
    assert (runs["tmp"] / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # compared with itself nothing changed
    same = compare(runs["v1"], runs["v1"], {}, {}, 0.001)
    assert same["points"]["changed"] == 0 and same["transitions"] == {}


def test_regions_that_differ_share_the_points_both_grids_have(runs):
    doc = compare(runs["v1"], runs["wider"], {}, {}, 0.001)

    def cells(folder):
        t = pq.read_table(folder / "points.parquet", columns=["x", "y"]).to_pydict()
        return {(round(x / 0.5), round(y / 0.5)) for x, y in zip(t["x"], t["y"], strict=True)}

    a, b = cells(runs["v1"]), cells(runs["wider"])
    assert doc["points"]["compared"] == len(a & b) > 0
    assert doc["points"]["only_a"] == len(a - b) and doc["points"]["only_b"] == len(b - a)


@pytest.mark.parametrize("other, says", [("coarse", "the grids differ (step 0.5 and 1 mm)"),
                                         ("other part", "against different parts")])  # fmt: skip
def test_another_step_or_another_part_is_refused_with_what_differs(runs, other, says):
    with pytest.raises(ParameterError) as exc:
        compare(runs["v1"], runs[other], {}, {}, 0.001)
    assert says in exc.value.message


def test_millcert_compare_writes_its_folder_and_says_what_changed(runs):
    out = runs["tmp"] / "cmp"
    r = millcert("compare", runs["v1"], runs["v2"], "--out", out)
    assert r.returncode == 1, r.stderr  # points changed
    assert "worse" in r.stdout and "block: certified -> not_certified" in r.stdout
    assert json.loads((out / "compare.json").read_text())["verdict_changed"] is True
    assert millcert("compare", runs["v1"], runs["v1"], "--out", out).returncode == 0
    r = millcert("compare", runs["v1"], runs["coarse"], "--out", out)
    assert r.returncode == 2 and "the grids differ" in r.stderr
    r = millcert("compare", runs["v1"], runs["tmp"], "--out", out)
    assert r.returncode == 2 and "not a report folder" in r.stderr
