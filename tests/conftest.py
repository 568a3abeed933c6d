"""Fixtures shared by the whole suite, each built once per session: the test part (the B-rep,
and the nominal part with its kernels ready) and a real server over HTTP."""

import pytest

from cad.testpart import TestPart, TestPartParams, build_testpart
from service.geometry.nominal import NominalPart, nominal_part
from tests.server import Server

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
def server(tmp_path_factory):
    """`millcert serve` in a subprocess, on a free port, with its own data folder."""
    # a fuzzed download (a fine STL of another R) may be slow: the pool stops it at the job timeout
    s = Server(
        tmp_path_factory.mktemp("data"), max_upload_bytes=2_000_000, sync_timeout_s=120, job_timeout_s=150
    ).start()
    yield s
    s.stop()


@pytest.fixture(scope="session")
def client(server):
    with server.client() as c:
        yield c
