"""The whole-part checks the tiled, streamed and clustered runs are compared with, computed once
for the session (untiled: one tile); the modules that use them run on one xdist worker
(group "whole-part") so that it is computed once in all."""

import pytest

from service.check.params import CheckParams
from service.check.run import run_check
from tests.helpers.toolpaths import part_paths

WHOLE = CheckParams(5.0, grid_step=1.0)


@pytest.fixture(scope="session")
def untiled(part):
    """{name: the untiled check} of tests.helpers.toolpaths.part_paths at WHOLE."""
    return {name: run_check(p, WHOLE, part, tile_points=10**9) for name, p in part_paths().items()}
