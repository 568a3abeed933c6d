"""Schema-driven fuzzing (schemathesis) of every endpoint of the committed openapi.json
against the running server: no server error, every response within the schema."""

from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import positive_data_acceptance

# its module-scoped fixtures are built once: every test of the module on one xdist worker
pytestmark = pytest.mark.xdist_group("fuzz")

# a batch's zip archive is bytes as any binary body (the fuzzer's bytes are no archive: a 422)
schemathesis.serializer.alias("application/zip", "application/octet-stream")
SCHEMA = schemathesis.openapi.from_path(Path(__file__).resolve().parents[2] / "openapi.json")


@SCHEMA.parametrize()
@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
def test_api_conforms_to_its_schema(case, server):
    excluded = []
    if case.operation.method.upper() == "POST" and case.operation.path in ("/v1/reports", "/v1/batches"):
        # the body is a toolpath file (G-code, APT, ...) or a zip of them: a grammar no OpenAPI
        # schema holds, so a schema-valid body is not a valid toolpath and its 422 is right
        excluded.append(positive_data_acceptance)
    if case.operation.method.upper() == "POST" and "probe-plans" in case.operation.path:
        # a plan's bounds hang together (the shaft not above the tip, the margin below the
        # approach), and measured results are DMIS or CSV: their 422 is right
        excluded.append(positive_data_acceptance)
    if case.operation.path == "/v1/toolpaths":
        # limits that hang on several fields at once (the passes a step-over needs over the
        # window, a tool larger than the part's R) are beyond a schema: their 422 is right
        excluded.append(positive_data_acceptance)
        if isinstance(case.body, dict) and case.body.get("window") is None:
            # every parameter is fuzzed, but over a 10 mm window: the whole part takes ~30 s a call
            case.body["window"] = [60.0, 60.0, 70.0, 70.0]
    fixed_part(case)
    case.call_and_validate(base_url=server.url, excluded_checks=excluded, timeout=180)


def fixed_part(case) -> None:
    """The test part's downloads fuzzed at R = 5: every other R is a new B-rep (15 s in a
    worker); the range of R is covered by tests/cad and tests/api/test_http."""
    if case.operation.path.startswith("/v1/testpart") and isinstance(case.query, dict):
        case.query["tool_radius"] = 5


@pytest.fixture(scope="module")
def tenants(tmp_path_factory, servers):
    """A server with tokens: tenant a fuzzes it, tenant b owns a report a must never see."""
    from tests.helpers.cli import make_token
    from tests.helpers.http import flat_zigzag_gcode

    data = tmp_path_factory.mktemp("fuzz-tenants")
    a, b = make_token(data, "fuzz", "a"), make_token(data, "other", "b")
    with servers.new(data, workers=1, max_upload_bytes=2_000_000, job_timeout_s=120) as s:
        with s.client() as c:
            r = c.post(
                "/v1/reports",
                params={"tool_radius": 5, "grid_step": 1},
                content=flat_zigzag_gcode(),
                headers={"Authorization": f"Bearer {b}"},
            )
            assert r.status_code == 201
        yield s, a, r.json()["id"]


@SCHEMA.parametrize()
@settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck))
def test_with_and_without_a_token_no_server_error_and_no_other_tenants_report(case, tenants):
    s, token, others = tenants
    for headers in ({"Authorization": f"Bearer {token}"}, {}):
        if case.operation.path == "/v1/toolpaths" and isinstance(case.body, dict) and case.body.get("window") is None:
            case.body["window"] = [60.0, 60.0, 70.0, 70.0]
        fixed_part(case)
        r = case.call(base_url=s.url, headers=headers, timeout=180)
        assert r.status_code < 500 or r.status_code in (503, 507), (r.status_code, r.content[:300])
        assert others.encode() not in r.content  # another tenant's report id never shows (bodies may be binary)
        if not headers and case.operation.path.startswith(("/v1/reports", "/v1/toolpaths", "/v1/batches")):
            # (the test part and its downloads are public: no tenant's data)
            assert r.status_code in (401, 404, 405, 413, 422), (case.operation.path, r.status_code)
