"""The machining-process link as the tests drive it over HTTP: a report of a technique-a path
over the dome, its probe plan, and the virtual CMM's results of the part as milled posted
against it."""

import numpy as np

from service.cmm.measure import machine_error, virtual_cmm, write_results

DOME = {"technique": "a", "format": "gcode", "window": [18, 53, 62, 97], "scallop": 0.05}
BULL_DOME = {**DOME, "window": [40, 75, 62, 97], "tool_shape": "bull", "corner_radius": 2.0}


def report_of_the_dome(client, asked=DOME):
    r = client.post("/v1/toolpaths", json=asked)
    assert r.status_code == 200
    region = ",".join(str(v) for v in asked["window"])
    rep = client.post("/v1/reports", params={"tool_radius": 5, "grid_step": 0.5, "region": region}, content=r.content)
    assert rep.status_code == 201, rep.text
    return rep.json()["id"], r.content


def measured_dome(client, field="thermal", tolerance=0.005, asked=DOME):
    """A report of the dome, its plan, and the virtual CMM's results of the part as milled (the
    simulated surface plus a machine error field, 2 µm noise) posted against it: (report id,
    plan, plan body, the measurement's answer, the field where measured)."""
    rid, program = report_of_the_dome(client, asked)
    r = client.post(f"/v1/reports/{rid}/probe-plans", json={"spacing": 6.0})
    assert r.status_code == 201, r.text
    plan = r.json()
    body = client.get(plan["links"]["plan"]).json()
    P = np.array([q["P"] for q in body["points"]])
    n = np.array([q["n"] for q in body["points"]])
    from service.check.admission import prepare
    from service.check.params import CheckRequest
    from service.cmm.simulated import simulated_for

    path, _ = prepare(program, CheckRequest(tool_radius=5.0))  # with the cutter its comments name
    e_s = simulated_for(path, P, n, 5.0)
    ok = np.isfinite(e_s)
    truth = machine_error(field, 0.02, P, n)
    M = virtual_cmm(P, n, np.where(ok, e_s, 0), truth, 0.002, seed=3)
    labels = [q["label"] for q in body["points"]]
    results = write_results([lab for lab, k in zip(labels, ok, strict=True) if k], M[ok], n[ok], "virtual")
    m = client.post(plan["links"]["measurements"], content=results.encode(), params={"machine_tolerance": tolerance})
    assert m.status_code == 201, m.text
    return rid, plan, body, m.json(), truth[ok]
