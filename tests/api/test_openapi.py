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


def test_the_api_process_loads_no_cad_kernel():
    """The API only moves bytes and waits: importing the app loads neither OpenCascade nor
    CadQuery (the workers and readers do; the API's memory stays some 140 MB, not 520)."""
    import subprocess
    import sys

    probe = "import sys, api.main; print(sorted({m.split('.')[0] for m in sys.modules} & {'OCP', 'cadquery'}))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout
