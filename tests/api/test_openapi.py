"""The committed openapi.json is the app's: regenerate it with `python -m api.openapi_export`."""

import json

from api.openapi_export import ROOT, document


def test_openapi_json_matches_the_app():
    committed = (ROOT / "openapi.json").read_text()
    assert json.loads(committed) == json.loads(document()), "openapi.json drifted: run python -m api.openapi_export"


def test_openapi_names_the_contract():
    doc = json.loads(document())
    post = doc["paths"]["/v1/reports"]["post"]
    names = {p["name"] for p in post["parameters"]}
    assert {
        "format",
        "units",
        "reference",
        "tool_radius",
        "grid_step",
        "chordal",
        "scallop",
        "lower",
        "upper",
        "iso_t",
    } <= names
    assert {"201", "202", "413", "422", "503"} <= set(post["responses"])
    assert {
        "/v1/testpart",
        "/v1/testpart/model.step",
        "/v1/testpart/model.stl",
        "/v1/testpart/surfaces.step",
        "/v1/reports/{report_id}",
        "/v1/reports/{report_id}/points.csv",
        "/v1/reports/{report_id}/map.png",
        "/v1/reports/{report_id}/report.html",
        "/healthz",
        "/readyz",
    } <= set(doc["paths"])
