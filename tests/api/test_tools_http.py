"""Cutters over HTTP on the suite's real server: a G-code program with three tool changes and
the post's tool comments, checked by a worker with each segment's tool; the same program with
a tool table; bad tools and undefined T numbers are 422 problems naming the parameter or the
line; a probe plan of a non-ball toolpath is refused before anything is stored."""

from tests.helpers.http import assert_problem
from tests.helpers.toolpaths import three_tool_gcode


def _with_table(client, table: str, grid_step: float = 0.2) -> dict:
    """The report of the three-tool program without its comments, its tools from this table."""
    r = client.post(
        "/v1/reports",
        params={"grid_step": grid_step, "region": "2,40,48,50", "tools": table},
        content=three_tool_gcode(comments=False),
    )
    assert r.status_code == 201, r.text
    return r.json()


def test_three_tool_changes_over_http(client, server):
    r = client.post(
        "/v1/reports",
        params={"grid_step": 0.2, "region": "2,40,48,50"},
        content=three_tool_gcode(),
        headers={"content-type": "application/octet-stream"},
    )
    assert r.status_code == 201, r.text
    rep = r.json()
    assert [t["shape"] for t in rep["tools"]] == ["flat", "bull", "ball"]
    assert [t["number"] for t in rep["tools"]] == [1, 2, 3]
    assert rep["tools"][1]["corner_radius"] == 2.0 and rep["tools"][1]["reachability"] is True
    assert rep["parameters"]["tool_radius"] == 5.0
    assert {p["tool"] for p in rep["worst_points"]} <= {0, 1, 2}
    bull = [f for f in rep["faces"] if f["face"] == "block:top"][0]
    assert bull["max"] > 0.26  # the bull-nose's cusp, 0.268 mm, is on the block top
    again = _with_table(client, '{"1": "flat,10", "2": "bull,10,2", "3": "ball,10"}')
    assert again["summary"] == rep["summary"]
    # a probe plan takes its points from the contacts of each tool's own drop-cutter: of more
    # than one of the three here
    plan = client.post(f"/v1/reports/{rep['id']}/probe-plans", json={})
    assert plan.status_code == 201, plan.text
    points = client.get(plan.json()["links"]["plan"]).json()["points"]
    lines = three_tool_gcode().decode().splitlines()
    changes = [k + 1 for k, text in enumerate(lines) if text.startswith(("T2 M6", "T3 M6"))]
    tools_planned = {sum(q["toolpath_line"] > c for c in changes) for q in points}
    assert len(points) > 0 and len(tools_planned) >= 2, tools_planned
    # a tapered tool has its drop-cutter too: its program gets a plan
    rep2 = _with_table(client, '{"1": "flat,10", "2": "tapered,1,5,30", "3": "ball,10"}', grid_step=0.5)
    assert [t["reachability"] for t in rep2["tools"]] == [True, True, True]
    assert client.post(f"/v1/reports/{rep2['id']}/probe-plans", json={}).status_code == 201
    # a drill too (its 118° cone has the slope of the smooth feature's NURBS patch somewhere,
    # where its drop-cutter looks for contacts inside the patch)
    rep3 = _with_table(client, '{"1": "flat,10", "2": "drill,6,118", "3": "ball,10"}', grid_step=0.5)
    assert [t["reachability"] for t in rep3["tools"]] == [True, True, True]
    assert client.post(f"/v1/reports/{rep3['id']}/probe-plans", json={}).status_code == 201


def test_bad_tools_are_422(client):
    body = assert_problem(client.post("/v1/reports", params={"tool": "bull,10,7"}, content=three_tool_gcode()), 422)
    assert "tool" in body["detail"]
    body = assert_problem(
        client.post("/v1/reports", params={"tools": '{"1": "flat,10"}'}, content=three_tool_gcode(comments=False)), 422
    )
    lines = three_tool_gcode(comments=False).decode().splitlines()
    assert [e["code"] for e in body["errors"]] == ["tool-undefined", "tool-undefined"]
    assert [lines[e["line"] - 1] for e in body["errors"]] == ["T2 M6", "T3 M6"]
    body = assert_problem(client.post("/v1/reports", params={"tools": "{1: flat}"}, content=three_tool_gcode()), 422)
    assert "tools" in body["detail"]


def test_a_bull_nose_reference_toolpath_over_http_checks_back(client):
    """POST /v1/toolpaths with a bull-nose: the G-code names it (the post-style comment and
    T1 M6), and posted back as it is, the report's tool is that bull-nose, judged for reach;
    a corner radius on a ball, or a bull-nose with technique b, is a 422 naming the field."""
    body = {"technique": "a", "tool_shape": "bull", "corner_radius": 2, "window": [80, 150, 100, 200]}
    r = client.post("/v1/toolpaths", json=body, timeout=300)
    assert r.status_code == 200, r.text
    assert "(T1 D=10 CR=2 - BULL NOSE END MILL)" in r.text and "\nT1 M6\n" in r.text
    rep = client.post(
        "/v1/reports", params={"grid_step": 0.25, "region": "82,152,98,198"}, content=r.content,
        headers={"content-type": "application/octet-stream"}, timeout=300,
    )  # fmt: skip
    assert rep.status_code == 201, rep.text
    tools = rep.json()["tools"]
    assert [(t["shape"], t["corner_radius"], t["reachability"]) for t in tools] == [("bull", 2.0, True)]
    assert rep.json()["summary"]["gouge"] == 0 and rep.json()["summary"]["unreachable"] > 0
    for bad, field in (({"tool_shape": "ball"}, "corner_radius"), ({"technique": "b"}, "tool_shape")):
        problem = assert_problem(client.post("/v1/toolpaths", json={**body, **bad}), 422)
        assert field in str(problem)
