"""What a worker process does with a task: compute a stored check and save its results, make
a report's derived files, a reference toolpath file, or a download of the test part (its
B-rep builds and meshes are heavy: never in the API process). Each task's end is written by the
worker itself; a fault of the store while writing it propagates, for the dispatcher to record
(service.runtime.jobs)."""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cad import catalog
from cad.errors import CadError
from cad.limits import PartLimits
from service.check.certify import report_bytes
from service.check.compare import compare
from service.check.derived import DERIVED_FILES, ON_REQUEST, make_file
from service.check.junit import row_fields
from service.check.params import CheckParams, PartModel
from service.check.report import summarize
from service.check.run import run_check
from service.check.stream import stream_check
from service.errors import EngineError, MillcertError, ParameterError, StorageError, new_error_id
from service.geometry.customer import describe_part
from service.geometry.nominal import NominalPart, customer_nominal, nominal_part
from service.geometry.nominal_cache import NominalCache
from service.runtime.cmm_work import run_measurement, run_plan
from service.runtime.database import fault
from service.runtime.files import write_atomic
from service.runtime.parts import Parts
from service.runtime.storage import Store
from service.runtime.stored_toolpath import load_toolpath
from service.toolpath.generate.files import toolpath_file
from service.toolpath.generate.params import GenerateLimits, GenerateParams
from service.toolpath.model import Toolpath

log = logging.getLogger("millcert.jobs")


def run_task(
    store: Store,
    task: Any,
    on_item: Callable[[str], None] | None = None,
    engine: Any = None,
    cache: NominalCache | None = None,
) -> dict | None:
    """Do one task (service.runtime.jobs.Task); None, or the problem it ended with. A batch
    calls `on_item(report id)` as each of its checks starts; checks compute their tiles on
    `engine` (service.check.engines; None: here) with the nominal heights of `cache` (None: the
    data folder's)."""
    if task.kind == "check":
        error = run_job(store, task.id, engine=engine, cache=cache)
        if error is None:
            make_files(store, task.id, eager=True)
        return error
    if task.kind == "files":
        make_files(store, task.id)
        return None
    if task.kind == "batch":
        run_batch(store, task.payload["items"], on_item, engine, cache)
        return None
    if task.kind == "toolpath":
        p = task.payload
        try:
            toolpath_file(
                GenerateParams(**{**p["params"], "window": _window(p["params"]["window"])}),
                p["format"],
                p["part_tool_radius"],
                store.root / "toolpaths",
                GenerateLimits(**p["limits"]),
                model=p.get("model"),
            )
        except MillcertError as exc:
            return {"title": "Invalid request", "status": 422, "detail": str(exc), "error": exc}
        return None
    if task.kind == "compare":
        try:
            run_compare(store, task.id, **task.payload)
        except MillcertError as exc:
            return {"title": "Not comparable", "status": 422, "detail": str(exc), "error": exc}
        return None
    if task.kind == "plan":
        return run_plan(store, task.id)
    if task.kind == "measure":
        return run_measurement(store, task.payload["plan_id"], task.id)
    if task.kind in ("part", "customer-file"):  # a download of the test part's, or of a customer's part
        try:
            data = part_file(**task.payload) if task.kind == "part" else customer_file(**task.payload)
        except (CadError, MillcertError) as exc:
            field = "tool_radius" if task.kind == "part" else "part"
            return {
                "title": "Invalid parameter",
                "status": 422,
                "detail": str(exc),
                "error": ParameterError(field, str(exc)),
            }
        folder = store.root / "parts"
        folder.mkdir(exist_ok=True)
        write_atomic(folder / task.id, data)
        return None
    if task.kind == "describe-part":  # a customer's STEP file staged by the API (runtime/parts.py)
        folder = Path(task.payload["folder"])
        try:
            record = describe_part(
                (folder / "upload.bin").read_bytes(), task.payload["name"], PartLimits(**task.payload["limits"])
            )
        except MillcertError as exc:
            return {"title": "Invalid part", "status": 422, "detail": str(exc), "error": exc}
        write_atomic(folder / "part.json", json.dumps(record).encode(), fsync_dir=False)
        return None
    raise ValueError(f"unknown task kind {task.kind!r}")


def run_compare(store: Store, key: str, a: str, b: str, threshold: float) -> None:
    """Report b against report a (service.check.compare), kept in comparisons/<key>/:
    compare.json and map.png, written whole (a folder renamed into place) from files checked
    against their checksums."""
    recs = [store.get(a), store.get(b)]
    for rec in recs:
        if rec is None or rec.status != "done":
            raise ParameterError("b", "a report compared is no longer done")
        store.verified(rec, "report.json")
        store.verified(rec, "points.parquet")
    about = [{"id": r.id, "filename": r.filename, "created": r.created} for r in recs if r is not None]
    root = store.root / "comparisons"
    tmp = root / f".{key}.{os.getpid()}.tmp"
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        doc = compare(store.folder(a), store.folder(b), about[0], about[1], threshold, tmp / "map.png")
        write_atomic(tmp / "compare.json", json.dumps(doc).encode(), fsync_dir=False)
        os.replace(tmp, root / key)
    except OSError:
        if (root / key).is_dir():  # made meanwhile by another worker: the same comparison
            return
        raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def nominal_for(store: Store, params: CheckParams) -> NominalPart:
    """The part a stored check is against: the test part of its parameters, or the customer's
    part it names, read from the store (the bytes it was admitted with, or the job fails)."""
    if isinstance(params.part, PartModel):
        m = params.part
        return customer_nominal(str(Parts(store).model_file(m.id, m.sha256)), m.sha256, m.origin)
    return nominal_part(params.part)


PART_FILES = ("feature_map", "step", "surfaces_step", "stl", "picture")


def part_file(what: str, tool_radius: float, tolerance: float = 0.01, angle: float = 5.0) -> bytes:
    """A download of the test part (its B-rep built, and kept, in this worker)."""
    if what == "feature_map":
        return json.dumps(catalog.feature_map(tool_radius)).encode()
    if what == "step":
        return catalog.step(tool_radius)
    if what == "surfaces_step":
        return catalog.surfaces_step(tool_radius)
    if what == "stl":
        return catalog.stl(tool_radius, tolerance, angle)
    if what == "picture":
        return catalog.picture(tool_radius)
    raise ValueError(f"unknown part file {what!r}")


CUSTOMER_FILES = ("stl", "picture")


def customer_file(
    file: str, sha256: str, what: str, name: str = "", tolerance: float = 0.01, angle: float = 5.0
) -> bytes:
    """A download of a customer's part (the STEP file of `sha256`): its binary STL (chordal
    `tolerance` mm, `angle` degrees), or its picture, faces coloured by feature."""
    from cad.export import mesh, stl_bytes
    from cad.render import render

    model = customer_nominal(file, sha256).part
    if what == "stl":
        return stl_bytes(mesh(model, tolerance, angle, skip_unmeshed=True))
    if what == "picture":
        out = Path(file).with_name(f".picture.{os.getpid()}.png")
        try:
            render(model, out, title=f"{name}: {len(model.faces)} faces" if name else "")
            return out.read_bytes()
        finally:
            out.unlink(missing_ok=True)
    raise ValueError(f"unknown part file {what!r}")


def _window(w: list | tuple | None) -> tuple | None:
    return None if w is None else tuple(w)


NOMINAL_CACHE_BYTES = 4 << 30  # the nominal heights kept for the workers, at most


def nominal_cache(folder: Path) -> NominalCache:
    """The nominal heights every worker shares, in `folder` (by default the data folder's
    cache/nominal: MILLCERT_NOMINAL_CACHE_DIR)."""
    return NominalCache(folder, NOMINAL_CACHE_BYTES)


def run_job(
    store: Store,
    report_id: str,
    progress: Callable[[float, str], None] | None = None,
    engine: Any = None,
    cache: NominalCache | None = None,
) -> dict | None:
    """Compute one stored job and save its results; None, or the problem it failed with. A job
    no longer queued (cancelled, or ended by a restarted service) is left as it is."""
    rec = store.get(report_id)
    if rec is None or rec.status != "queued":
        log.warning("job %s: not queued (%s); left as it is", report_id, rec.status if rec else "no such job")
        return None
    if not store.claim(report_id):  # another dispatcher's worker took it first: one run
        log.info("job %s: claimed by another worker first; not run here", report_id)
        return None
    log.info("job %s: claimed by worker %d", report_id, os.getpid())
    written: Path | None = None
    raster_file: Path | None = None
    try:
        params = CheckParams.from_json(rec.request["check"])
        path = load_toolpath(store.verified(rec, "toolpath.npz"))

        def report(frac: float, stage: str) -> None:
            store.update(report_id, progress=round(0.95 * frac, 3), stage=stage)
            if progress:
                progress(frac, stage)

        # the points go to points.parquet as the tiles come, under a name of the worker's own
        # that the store renames once, when the report is saved; the rest of the report is
        # made of the tally and the raster
        written = store.folder(report_id) / f".points.parquet.{os.getpid()}.check"
        result = stream_check(
            path, params, written, nominal_for(store, params), in_place=True, progress=report,
            cache=cache or nominal_cache(store.root / "cache" / "nominal"), engine=engine,
        )  # fmt: skip
        rep = summarize(result, report_id, rec.request.get("parameters"))
        rep["filename"] = rec.filename
        if rec.request.get("warnings"):
            rep["warnings"] = rec.request["warnings"]
        raster_file = result.raster_file  # result.npz, where the cluster's merge wrote it
        digests = {n: store.write_file(report_id, n, data) for n, data in report_bytes(result, rep).items()}
        if raster_file is not None:
            digests["result.npz"] = store.keep_file(report_id, "result.npz", raster_file)
            raster_file = None
        digests["points.parquet"] = store.keep_file(report_id, "points.parquet", written)
        store.add_files(report_id, digests)
        written = None
        summary = {"verdict": rep["verdict"], **rep["summary"], "row": row_fields(rep)}
        store.update(report_id, status="done", progress=1.0, stage="done", verdict=rep["verdict"], summary=summary)
        return None
    except (StorageError, OSError, sqlite3.Error) as exc:
        if isinstance(exc, StorageError) and exc.kind == "damaged":
            store.fail(report_id, "Stored toolpath damaged", str(exc), 410)
            return {"status": 410, "detail": str(exc)}
        raise fault(exc) from exc  # the dispatcher records it, when the store lets it
    except EngineError as exc:  # the cluster, not the request: a 503 the client may retry
        store.fail(report_id, "Engine unavailable", str(exc), 503)
        return {"status": 503, "detail": str(exc)}
    except MillcertError as exc:
        store.fail(report_id, "Check failed", str(exc), 422)
        return {"status": 422, "detail": str(exc)}
    except Exception as exc:  # noqa: BLE001 — any bug must end the job as failed, with its reason
        # the traceback to the log under an id; the job (and so its client) gets the id
        eid = new_error_id()
        log.error("error %s: job %s failed", eid, report_id, exc_info=exc)
        detail = f"the check failed inside the server; its log has the details under error id {eid}"
        store.fail(report_id, "Internal error", detail, 500, error_id=eid)
        return {"status": 500, "detail": detail}
    finally:
        for left in (written, raster_file):  # a check that did not end as a report leaves no file behind
            if left is not None:
                left.unlink(missing_ok=True)


def run_batch(
    store: Store,
    items: list[str],
    on_item: Callable[[str], None] | None = None,
    engine: Any = None,
    cache: NominalCache | None = None,
) -> None:
    """A batch (service.runtime.batches): each of its checks still queued, in turn."""
    for rid in items:
        rec = store.get(rid)
        if rec is None or rec.status != "queued":
            continue  # done, cancelled, or failed by a worker that died on it
        if on_item is not None:
            on_item(rid)
        if run_job(store, rid, engine=engine, cache=cache) is None:
            make_files(store, rid, eager=True)


def make_files(store: Store, report_id: str, eager: bool = False) -> None:
    """The derived files of a done report (DERIVED_FILES; `eager`, after its check: all but
    those made on request), each made once, atomically, with its checksum."""
    rec = store.get(report_id)
    if rec is None or rec.status != "done":
        return
    folder = store.folder(report_id)
    store.verified(rec, "result.npz")
    store.verified(rec, "report.json")
    if "points.parquet" in (rec.files or {}):
        store.verified(rec, "points.parquet")  # points.csv's rows, and the raster's points
    about = {"report_id": rec.id, "filename": rec.filename, "created": rec.created,
             "upload_sha256": (rec.files or {}).get("upload.bin")}  # fmt: skip
    made = {}
    for name in DERIVED_FILES:
        if name in (rec.files or {}) or (eager and name in ON_REQUEST):
            continue
        tmp = folder / f".{name}.{os.getpid()}.make.tmp"
        try:
            make_file(folder, name, tmp, about)
            made[name] = store.keep_file(report_id, name, tmp)
        finally:
            tmp.unlink(missing_ok=True)
    if made or not eager:  # every file made: what the report reserved of its quota is given back
        store.add_files(report_id, made, complete=not eager)


def compile_kernels(say: Callable[[str], None] | None = None) -> None:
    """Every numba kernel compiled into its on-disk cache, so that no process compiles one
    later (install time: `make`, `millcert prepare`): a check with each cutter (Z-buffer,
    reach, the shank's collisions), technique a with each (drop-cutters, cusps) over a few mm,
    a probe plan and its simulated deviations. A few minutes on a new machine; seconds
    when the cache is there."""
    from service.cmm.params import PlanParams
    from service.cmm.plan import probe_plan
    from service.cmm.simulated import simulated_for
    from service.toolpath.generate.files import generate
    from service.toolpath.generate.params import GenerateParams, tool_of

    tell = say or (lambda _: None)
    tell("the part and the ball's kernels")
    warm_up()
    part = nominal_part()
    window = (20.0, 60.0, 30.0, 70.0)  # the dome's blend: planes, a torus, a sphere
    cutters = {
        "flat": GenerateParams(tool_shape="flat", window=window, scallop=0.2),
        "bull": GenerateParams(tool_shape="bull", corner_radius=2.0, window=window, scallop=0.2),
        "tapered": GenerateParams(
            tool_shape="tapered", tool_radius=1.0, taper_angle=5.0, flute_length=20.0, window=window, scallop=0.2
        ),
        "drill": GenerateParams(tool_shape="drill", tool_radius=3.0, point_angle=118.0, window=window, scallop=0.5),
        "ball": GenerateParams(window=window, scallop=0.2),
    }
    paths = {}
    for name, gp in cutters.items():
        tell(f"the {name} end's drop-cutter, cusps and Z-buffer")
        path = generate(part, gp)
        tool = tool_of(gp)
        with_shank = dataclasses.replace(tool, flute_length=max(tool.flute_length, 15.0))
        path.tools, path.tool = [with_shank], np.zeros(len(path), np.int64)
        run_check(path, CheckParams(5.0, grid_step=1.0, window=window), part)
        paths[name] = path
    tell("technique b, a probe plan and its simulated deviations, the slow twins' kernels")
    generate(part, GenerateParams(technique="b", window=window, scallop=0.2))
    plan = probe_plan(part, paths["ball"], 5.0, PlanParams(spacing=8.0))
    P = np.array([q.P for q in plan.points], float).reshape(-1, 3)
    n = np.array([q.n for q in plan.points], float).reshape(-1, 3)
    simulated_for(paths["ball"], P, n, 5.0)
    simulated_for(paths["bull"], P, n, 5.0)  # a cutter that is not one ball: the lines' kernels
    part.nominal_reference(np.linspace(20.0, 30.0, 3), np.linspace(60.0, 70.0, 3))


def warm_up(say: Callable[[str], None] | None = None) -> None:
    """Build the default part and run a tiny check, so that numba's kernels are compiled (or
    loaded from their cache) before the first job: the first job is then as fast as the rest.
    `say` hears each stage as it starts (what /readyz and the index page show meanwhile)."""
    tell = say or (lambda _: None)
    tell("building the test part's B-rep and its exact faces")
    part = nominal_part()
    tell("loading the numeric kernels (compiled once by `millcert prepare`; minutes if they are not)")
    pts = np.array([[1.0, 1.0, 0.0], [4.0, 1.0, 0.0], [4.0, 2.0, 0.0]])
    path = Toolpath(pts, np.zeros(3, bool), np.full(3, np.nan), np.arange(1, 4), np.zeros(3, bool), reference="tip")
    summarize(run_check(path, CheckParams(5.0, grid_step=1.0, window=(0, 0, 6, 4)), part))  # the tally's kernel too
