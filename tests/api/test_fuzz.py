"""Schema-driven fuzzing (schemathesis) of every endpoint of the committed openapi.json
against the running server: no server error, every response within the schema."""

from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import positive_data_acceptance

SCHEMA = schemathesis.openapi.from_path(Path(__file__).resolve().parents[2] / "openapi.json")


@SCHEMA.parametrize()
@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
def test_api_conforms_to_its_schema(case, server):
    excluded = []
    if case.operation.method.upper() == "POST" and case.operation.path == "/v1/reports":
        # the body is a toolpath file (G-code, APT, ...): a grammar no OpenAPI schema holds,
        # so a schema-valid body is not a valid toolpath and its 422 is right
        excluded.append(positive_data_acceptance)
    if case.operation.path == "/v1/toolpaths":
        # limits that hang on several fields at once (the passes a step-over needs over the
        # window, a tool larger than the part's R) are beyond a schema: their 422 is right
        excluded.append(positive_data_acceptance)
        if isinstance(case.body, dict) and case.body.get("window") is None:
            # every parameter is fuzzed, but over a 10 mm window: the whole part takes ~30 s a call
            case.body["window"] = [60.0, 60.0, 70.0, 70.0]
    case.call_and_validate(base_url=server.url, excluded_checks=excluded, timeout=180)
