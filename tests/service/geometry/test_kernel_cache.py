"""numba's on-disk cache serves the kernels that take named tuples: a second process loads
every kernel a check runs from the cache and compiles none (a first one may compile)."""

import json
import sys

from tests.helpers.processes import run

PROBE = """
import json
from service.geometry.kernels import ball_drop, project, trim, cells, zbuffer
from service.runtime.work import warm_up
warm_up()
kernels = {"project_many": project.project_many, "drop_many": ball_drop.drop_many, "build_raster": trim.build_raster,
           "cell_lists": cells.cell_lists, "zbuffer_tools": zbuffer.zbuffer_tools}
print(json.dumps({k: [sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values())]
                  for k, f in kernels.items()}))
"""


def _stats() -> dict:
    out = run([sys.executable, "-c", PROBE], timeout=900, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_second_process_compiles_no_kernel():
    _stats()  # fills the cache if it was cold
    stats = _stats()
    assert all(misses == 0 for _, misses in stats.values()), stats
    assert all(hits >= 1 for hits, _ in stats.values()), stats
