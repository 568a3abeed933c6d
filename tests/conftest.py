"""Fixtures shared by the whole suite, each built once per session (per xdist worker): the test
part (the B-rep, and the nominal part with its kernels ready), the servers over real HTTP, and
a PostgreSQL."""

import os

import pytest

# under pytest-xdist the cores are shared by the workers: numba's threads divide them (set
# before numba is imported, by any test module)
if os.environ.get("PYTEST_XDIST_WORKER") and not os.environ.get("NUMBA_NUM_THREADS"):
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    os.environ["NUMBA_NUM_THREADS"] = str(max(1, (os.cpu_count() or 1) // workers))

from cad.layout import TestPartParams  # noqa: E402
from cad.testpart import TestPart, build_testpart  # noqa: E402
from service.geometry.nominal import NominalPart, nominal_part  # noqa: E402
from tests.helpers.server import Servers  # noqa: E402

R = 5.0  # the tool radius the suite's part is built for, mm


@pytest.fixture(scope="session")
def testpart() -> TestPart:
    """The labelled B-rep of the test part at R = 5."""
    return build_testpart(TestPartParams(R))


@pytest.fixture(scope="session")
def part() -> NominalPart:
    """The nominal part at R = 5: the B-rep with its exact-face kernels (projection, drop-cutter)."""
    return nominal_part(TestPartParams(R))


@pytest.fixture(scope="session")
def servers(tmp_path_factory):
    """Real servers: `servers.get(**settings)` one shared by every test that asks for the same
    settings, `servers.new(data_dir, **settings)` one of the test's own; all with one
    nominal-cache folder, all stopped at the end."""
    root = tmp_path_factory.mktemp("servers")
    pool = Servers(root, root / "nominal-cache")
    yield pool
    pool.close()


@pytest.fixture(scope="session")
def server(servers):
    """The suite's default server (two workers; small uploads; a fuzzed download, such as a fine
    STL of another R, may be slow: the pool stops it at the job timeout)."""
    return servers.get(max_upload_bytes=2_000_000, sync_timeout_s=120, job_timeout_s=150)


@pytest.fixture(scope="session")
def client(server):
    with server.client() as c:
        yield c


@pytest.fixture(scope="session")
def postgres():
    """A PostgreSQL server's URL: the machine's own where one answers, else a throwaway one
    started for the session (tests.helpers.postgres)."""
    from tests.helpers.postgres import PostgresServer

    with PostgresServer.running() as pg:
        yield pg
