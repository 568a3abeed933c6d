"""A check computed tile by tile is the untiled check bit for bit: every point's value, the
machined grid, the rapids through material and the report's JSON, for tiles that cut through
every feature of the part, with one ball and with tool changes (flat, bull-nose and ball)."""

import numpy as np
import pytest

from service.check.params import CheckParams
from service.check.run import run_check, tile_ranges
from service.toolpath.model import Toolpath
from tests.helpers.checks import assert_same_check
from tests.helpers.toolpaths import part_paths

pytestmark = pytest.mark.xdist_group("whole-part")


@pytest.mark.parametrize("name", ["ball", "tool changes"])
@pytest.mark.parametrize("side", [17, 64])
def test_a_tiled_check_is_the_untiled_one_bit_for_bit(part, untiled, name, side):
    ref = untiled[name]
    assert len(tile_ranges(len(ref.ys), len(ref.xs), side * side)) > 9  # tiles through every feature
    # the statuses the tiles must agree on are all there
    assert {0, 1, 2, 3, 4} <= set(np.unique(ref.status).tolist()) and ref.rapid_cuts
    res = run_check(part_paths()[name], CheckParams(5.0, grid_step=1.0), part, tile_points=side * side)
    assert_same_check(res, ref)


def test_tiles_that_no_segment_reaches(part):
    """A path in one corner, the whole part checked in tiles: most tiles have no segment."""
    pts = np.array([[10.0, 10.0, 0.0], [30.0, 10.0, 0.0], [30.0, 14.0, 0.0], [10.0, 14.0, 0.0]])
    path = Toolpath(pts, np.zeros(4, bool), np.full(4, 500.0), np.arange(1, 5), np.zeros(4, bool), reference="tip")
    params = CheckParams(5.0, grid_step=2.0)
    assert_same_check(
        run_check(path, params, part, tile_points=20 * 20), run_check(path, params, part, tile_points=10**9)
    )


def test_tiles_cover_the_grid_once_in_row_order():
    for ny, nx, points, multiple in ((101, 57, 400, 1), (101, 57, 400, 4), (10, 1000, 50, 1), (33, 7, 10**6, 3)):
        boxes = tile_ranges(ny, nx, points, multiple)
        seen = np.zeros((ny, nx), int)
        for k, (j0, j1, i0, i1) in enumerate(boxes):
            assert (i0, i1) == (0, nx)  # whole rows: tile after tile is the grid's row order
            assert (j1 - j0) * nx <= max(points, nx * multiple)
            assert j0 % multiple == 0 and (j1 - j0) % multiple == 0 or k == len(boxes) - 1
            seen[j0:j1, i0:i1] += 1
        assert (seen == 1).all() and [b[0] for b in boxes] == sorted(b[0] for b in boxes)


def test_the_nominal_cache_gives_the_same_check_and_survives_damage(part, untiled, tmp_path):
    from service.geometry.nominal_cache import NominalCache

    path, params, ref = part_paths()["ball"], CheckParams(5.0, grid_step=1.0), untiled["ball"]
    cache = NominalCache(tmp_path / "nominal")
    first = run_check(path, params, part, tile_points=64 * 64, cache=cache)
    n_tiles = len(tile_ranges(len(ref.ys), len(ref.xs), 64 * 64))
    assert (cache.hits, cache.misses) == (0, n_tiles) and len(list(cache.folder.glob("*.npz"))) == n_tiles
    assert_same_check(first, ref)
    again = NominalCache(tmp_path / "nominal")  # another worker, the same folder
    assert_same_check(run_check(path, params, part, tile_points=64 * 64, cache=again), ref)
    assert (again.hits, again.misses) == (n_tiles, 0)
    # a damaged file is computed again; another grid is another key
    victim = sorted(cache.folder.glob("*.npz"))[0]
    victim.write_bytes(b"not an npz")
    third = NominalCache(tmp_path / "nominal")
    assert_same_check(run_check(path, params, part, tile_points=64 * 64, cache=third), ref)
    assert (third.hits, third.misses) == (n_tiles - 1, 1)
    other = NominalCache(tmp_path / "nominal")
    run_check(path, CheckParams(5.0, grid_step=1.0, window=(0, 0, 50, 50)), part, cache=other)
    assert other.misses == 1
    # kept under its size: the files read longest ago go first
    small = NominalCache(tmp_path / "nominal", max_bytes=1)
    run_check(path, CheckParams(5.0, grid_step=2.0), part, cache=small)
    assert len(list(small.folder.glob("*.npz"))) == 0


def test_the_reach_of_the_nominal_points_is_kept_per_tool(part, untiled, tmp_path):
    """The reach test's first question (does the tool come down onto the nominal point?) is
    kept per grid and tool: a second check reads it, and is the same; another tool is another
    key; the answers kept are the ones used (a grid saying 'reachable' everywhere leaves fewer
    points unreachable: only those the machined point's own question blocks)."""
    from service.geometry.nominal_cache import NominalCache

    path, params, ref = part_paths()["ball"], CheckParams(5.0, grid_step=1.0), untiled["ball"]
    cache = NominalCache(tmp_path / "nominal")
    assert_same_check(run_check(path, params, part, tile_points=64 * 64, cache=cache), ref)
    grids = sorted(cache.folder.glob("*.npy"))
    assert cache.reach_hits == 0 and grids
    again = NominalCache(tmp_path / "nominal")
    assert_same_check(run_check(path, params, part, tile_points=64 * 64, cache=again), ref)
    assert again.reach_hits == len(grids)
    other = NominalCache(tmp_path / "nominal")
    run_check(path, CheckParams(4.0, grid_step=1.0), part, tile_points=64 * 64, cache=other)
    assert other.reach_hits == 0 and len(list(cache.folder.glob("*.npy"))) > len(grids)
    for g in grids:
        np.save(g, np.ones(np.load(g).shape, np.int8))
    told = run_check(path, params, part, tile_points=64 * 64, cache=NominalCache(tmp_path / "nominal"))
    assert (ref.status == 3).sum() > 0 and (told.status == 3).sum() < (ref.status == 3).sum()
    for g in grids:
        g.write_bytes(b"damaged")
    assert_same_check(run_check(path, params, part, tile_points=64 * 64, cache=NominalCache(tmp_path / "nominal")), ref)


def test_a_cache_that_cannot_be_written_only_means_no_cache(part, untiled, tmp_path):
    from service.geometry.nominal_cache import NominalCache

    blocked = tmp_path / "file"
    blocked.write_text("a file where the folder should be")
    cache = NominalCache(blocked / "nominal")
    assert_same_check(
        run_check(part_paths()["ball"], CheckParams(5.0, grid_step=1.0), part, cache=cache), untiled["ball"]
    )
