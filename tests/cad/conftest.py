"""The cad tests' `part` is the B-rep itself (tests/conftest.py's testpart)."""

import pytest


@pytest.fixture(scope="session")
def part(testpart):
    return testpart
