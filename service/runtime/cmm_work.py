"""What a worker does with a probe-plan task and a measurement task (service.runtime.plans
stores them): the plan from the report's toolpath copy, the three-way split of a measured
file against its plan. Faults of the store propagate, as in service.runtime.work."""

from __future__ import annotations

import io
import json
import logging
import sqlite3

from cad.layout import TestPartParams, layout
from service.check.params import Band
from service.cmm.dmis import write_program
from service.cmm.maps import points_csv, write_split_maps
from service.cmm.measure import read_measurements, surface_points, three_way
from service.cmm.params import PlanParams
from service.cmm.plan import plan_csv, plan_json, probe_plan
from service.errors import MillcertError, StorageError, new_error_id
from service.geometry.nominal import nominal_part
from service.runtime.database import fault
from service.runtime.plans import Plans
from service.runtime.storage import Store
from service.runtime.stored_toolpath import load_toolpath

log = logging.getLogger("millcert.jobs")


def _guarded(plans: Plans, plan_id: str, measurement_id: str | None, work) -> dict | None:  # type: ignore[no-untyped-def]
    """Run work() for a queued item; its end (done, or failed with the reason) recorded."""
    doc = plans.get(plan_id, measurement_id)
    if doc is None or doc["status"] != "queued" or not plans.update(plan_id, measurement_id, status="running"):
        return None
    try:
        summary = work(doc)
        plans.update(plan_id, measurement_id, status="done", summary=summary)
        return None
    except StorageError as exc:
        if exc.kind != "damaged":
            raise
        error = {"title": "Stored plan damaged", "status": 410, "detail": str(exc)}
    except (OSError, sqlite3.Error) as exc:
        raise fault(exc) from exc
    except MillcertError as exc:
        error = {"title": "Invalid request", "status": 422, "detail": str(exc)}
    except Exception as exc:  # noqa: BLE001 — a bug ends the item as failed, with an error id
        eid = new_error_id()
        log.error("error %s: plan task %s/%s failed", eid, plan_id, measurement_id, exc_info=exc)
        error = {"title": "Internal error", "status": 500, "error_id": eid, "detail": f"see the log, error id {eid}"}
    plans.update(plan_id, measurement_id, status="failed", error=error)
    return error


def run_plan(store: Store, plan_id: str) -> dict | None:
    plans = Plans(store)

    def work(doc: dict) -> dict:
        path = load_toolpath(io.BytesIO(plans.read(plan_id, None, "toolpath.npz")))
        part = nominal_part(TestPartParams(doc["part_tool_radius"]))
        plan = probe_plan(part, path, doc["tool_radius"], PlanParams(**doc["parameters"]))
        body = plan_json(plan)
        plans.write(plan_id, None, "program.dmi", write_program(plan, f"millcert plan {plan_id}").encode())
        plans.write(plan_id, None, "points.csv", plan_csv(plan).encode())
        plans.write(plan_id, None, "plan.json", json.dumps(body).encode())
        counts: dict = body["counts"]
        return counts

    return _guarded(plans, plan_id, None, work)


def run_measurement(store: Store, plan_id: str, measurement_id: str) -> dict | None:
    plans = Plans(store)

    def work(doc: dict) -> dict:
        import numpy as np

        plan_doc = plans.get(plan_id)
        plan = json.loads(plans.read(plan_id, None, "plan.json"))
        text = plans.read(plan_id, measurement_id, "upload.bin").decode("utf-8")
        measured = read_measurements(text, {q["label"] for q in plan["points"]}, doc.get("units"))
        P = {q["label"]: np.array(q["P"]) for q in plan["points"]}
        n = {q["label"]: np.array(q["n"]) for q in plan["points"]}
        surface = surface_points(measured, P, n, plan["parameters"]["tip_diameter"] / 2, doc["points"])
        assert plan_doc is not None
        part = nominal_part(TestPartParams(plan_doc["part_tool_radius"]))
        path = load_toolpath(io.BytesIO(plans.read(plan_id, None, "toolpath.npz")))
        band = Band.from_params(doc.get("chordal"), doc.get("scallop"))
        rep = three_way(
            part, plan, surface, path, plan_doc["tool_radius"], (band.lower, band.upper), doc["machine_tolerance"]
        )
        plans.write(plan_id, measurement_id, "measurement.json", json.dumps(rep).encode())
        plans.write(plan_id, measurement_id, "points.csv", points_csv(rep).encode())
        png = io.BytesIO()
        write_split_maps(rep, png, layout(plan_doc["part_tool_radius"]), f"measurement {measurement_id[:8]}")
        plans.write(plan_id, measurement_id, "maps.png", png.getvalue())
        return {**rep["summary"], "missing": len(rep["missing"]), "off_face": len(rep["off_face"])}

    return _guarded(plans, plan_id, measurement_id, work)
