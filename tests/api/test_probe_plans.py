"""The machining-process link over HTTP on the suite's real server: a report of a technique-a
path, its probe plan (DMIS valid by the strict reader), the virtual CMM's results posted
against it, the measurement report with the machine error recovered; bad results 422 with
their line, nothing stored for them; another tenant sees none of it (test_access covers the
tokens)."""

import numpy as np

from service.cmm.dmis import read_program
from service.cmm.measure import write_results
from tests.helpers.cmm import BULL_DOME, measured_dome, report_of_the_dome
from tests.helpers.faults import wait_for
from tests.helpers.http import assert_problem


def test_plan_measure_and_split_over_http(client, part):
    rid, plan, body, m, truth = measured_dome(client)
    assert plan["status"] == "done" and plan["summary"]["points"] > 20
    prog = client.get(plan["links"]["program"])
    assert prog.status_code == 200 and read_program(prog.text)
    rep = m["report"]
    got = np.array([p["machine_error"] for p in rep["points"]])
    assert np.sqrt(np.mean((got - truth) ** 2)) < 1.5 * 0.002
    assert rep["summary"]["verdicts"]["process"] == "not_certified"  # a 0.02 mm/100 mm drift over x 18–62
    csv = client.get(m["links"]["points"])
    assert csv.status_code == 200 and csv.text.startswith("label,feature,face,landed_on,x,y,z,e_measured")
    P = {q["label"]: q["P"] for q in body["points"]}
    for row in csv.text.splitlines()[1:]:
        cells = row.split(",")
        assert [float(c) for c in cells[4:7]] == P[cells[0]]  # the nominal point, as planned
    maps = client.get(m["links"]["maps"])
    assert maps.status_code == 200 and maps.content.startswith(b"\x89PNG") and len(maps.content) > 50_000
    again = client.get(m["links"]["self"]).json()
    assert again["summary"] == m["summary"]
    listed = client.get(f"/v1/reports/{rid}/probe-plans").json()
    assert [p["id"] for p in listed["items"]] == [plan["id"]] and listed["total"] == 1
    assert listed["items"][0]["links"]["program"] == plan["links"]["program"]
    assert_problem(client.get(f"/v1/reports/{'0' * 32}/probe-plans"), 404)


def test_a_bull_nose_program_is_planned_measured_and_split_over_http(client, part):
    """Technique a with a bull-nose (its tool in the program's comments): the plan's points
    are the bull-nose's contacts, the server's e_s is the bull-nose's, and the machine error
    is recovered as with a ball."""
    rid, plan, body, m, truth = measured_dome(client, asked=BULL_DOME)
    assert plan["status"] == "done" and plan["summary"]["points"] >= 10
    report = client.get(f"/v1/reports/{rid}").json()
    assert [t["shape"] for t in report["tools"]] == ["bull"]
    got = np.array([p["machine_error"] for p in m["report"]["points"]])
    assert np.sqrt(np.mean((got - truth) ** 2)) < 1.5 * 0.002


def test_bad_results_are_422_with_their_line_and_nothing_is_stored(client, server):
    rid, _ = report_of_the_dome(client)
    plan = client.post(f"/v1/reports/{rid}/probe-plans", json={"spacing": 10.0}).json()
    before = set((server.data_dir / "plans" / plan["id"]).glob("measurements/*"))
    bad = "DMISMN/'x',05.2\nUNITS/MM,ANGDEC\nFA(NOPE)=FEAT/POINT,CART,1,2,3\nENDFIL\n"
    body = assert_problem(client.post(plan["links"]["measurements"], content=bad.encode()), 422)
    assert body["errors"][0]["line"] == 3 and body["errors"][0]["code"] == "unknown-label"
    body = assert_problem(client.post(plan["links"]["measurements"], content=b"label,x,y,z\nP0001,1,2,3\n"), 422)
    assert body["errors"][0]["code"] == "units-missing"
    assert set((server.data_dir / "plans" / plan["id"]).glob("measurements/*")) == before
    assert_problem(client.get("/v1/probe-plans/" + "0" * 32), 404)
    assert_problem(client.post(f"/v1/reports/{'0' * 32}/probe-plans", json={}), 404)
    assert_problem(client.post(f"/v1/reports/{rid}/probe-plans", json={"spacing": -1}), 422)


def test_the_pages_make_a_plan_and_take_measured_results(client, part):
    from tests.helpers.server import csrf_of

    rid, _ = report_of_the_dome(client)
    csrf = csrf_of(client)
    page = client.get(f"/reports/{rid}")
    assert 'id="plan-form"' in page.text
    r = client.post(
        f"/reports/{rid}/probe-plan", data={"spacing": "8", "tip_diameter": "2", "csrf": csrf}, follow_redirects=True
    )
    assert r.status_code == 200 and "Probe plan" in r.text  # at once: the page follows the plan's job
    pid = str(r.url).rsplit("/", 1)[1]
    wait_for(lambda: "DMIS program" in client.get(f"/probe-plans/{pid}").text, timeout=120)
    body = client.get(f"/v1/probe-plans/{pid}/plan.json").json()
    P = np.array([q["P"] for q in body["points"]])
    n = np.array([q["n"] for q in body["points"]])
    results = write_results([q["label"] for q in body["points"]], P, n, "nominal")  # the part exactly nominal
    r = client.post(
        f"/probe-plans/{pid}/measure",
        params={"csrf": csrf},
        files={"file": ("r.dmi", results.encode())},
        data={"machine_tolerance": "0.05", "csrf": csrf},
        follow_redirects=True,
    )
    assert r.status_code == 200, r.text[:500]  # the measurement's page at once, refreshing itself
    page_url = str(r.url)
    text = wait_for(lambda: next((t for t in [client.get(page_url).text] if 'id="verdict-part"' in t), None), 120)
    assert 'id="verdict-part" class="certified"' in text  # nominal points: e_m = 0, in the band
    assert f"/probe-plans/{pid}" in client.get(f"/reports/{rid}").text  # the report lists its plan
    r = client.post(f"/reports/{rid}/probe-plan", data={"spacing": "8"})  # no CSRF token
    assert r.status_code == 403
