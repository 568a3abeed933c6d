"""The API tests' shared server with API tokens (tenants acme and bolt, a reader, an admin,
and the browser's shop), for the tests of access control over HTTP and in the browser."""

import pytest

from tests.helpers.cli import make_token

TOKENS = {
    "a": ("cam-a", "acme", "read,submit"),
    "b": ("cam-b", "bolt", "read,submit"),
    "reader": ("dash", "acme", "read"),
    "admin": ("ops", "ops", "admin"),
    "browser": ("browser", "shop", "read,submit"),
}


@pytest.fixture(scope="session")
def secured(tmp_path_factory, servers):
    """(server, {role: token}): one worker, a queue of 6, 2 jobs per tenant, 30 posts a minute."""
    data = tmp_path_factory.mktemp("secured")
    tokens = {role: make_token(data, *spec) for role, spec in TOKENS.items()}
    with servers.new(data, workers=1, queue_size=6, tenant_jobs=2, rate_per_minute=30, sync_timeout_s=120) as s:
        yield s, tokens
