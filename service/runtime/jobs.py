"""Running checks in a bounded pool of long-lived worker processes.

Each worker keeps the nominal part and the compiled kernels warm, takes one job at a time
and writes its results (files and database) itself, so that a finished job is saved even
if the service goes down. The dispatcher thread in the service hands queued jobs to idle
workers, watches them, and when a worker dies or overruns the time limit marks its job
failed with the reason and starts a new worker. Jobs are never lost: the database holds
them; the queue in memory is only their order.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.context import SpawnContext
from pathlib import Path

import numpy as np

from cad.testpart import TestPartParams
from service.check.certify import write_report_folder
from service.check.params import Band, CheckParams
from service.check.report import summarize
from service.check.run import run_check
from service.errors import MillcertError, new_error_id
from service.geometry.nominal import nominal_part
from service.runtime.storage import Store, load_toolpath
from service.toolpath.model import Toolpath

log = logging.getLogger("millcert.jobs")


@dataclass(frozen=True)
class PoolConfig:
    data_dir: Path
    workers: int = 2
    queue_size: int = 16
    job_timeout_s: float = 900.0


def params_to_json(params: CheckParams) -> dict:
    return {
        "tool_radius": params.tool_radius,
        "grid_step": params.grid_step,
        "band": {"lower": params.band.lower, "upper": params.band.upper, "source": params.band.source},
        "part_tool_radius": params.part.tool_radius,
        "stock_allowance": params.stock_allowance,
    }


def params_from_json(d: dict) -> CheckParams:
    return CheckParams(
        tool_radius=d["tool_radius"],
        grid_step=d["grid_step"],
        band=Band(**d["band"]),
        stock_allowance=d["stock_allowance"],
        part=TestPartParams(d["part_tool_radius"]),
    )


def run_job(store: Store, report_id: str, progress: Callable[[float, str], None] | None = None) -> None:
    """Compute one stored job and save its results (in whatever process calls it)."""
    rec = store.get(report_id)
    if rec is None:
        log.warning("job %s: no such job in the store", report_id)
        return
    store.update(report_id, status="running", progress=0.01, stage="starting")
    folder = store.folder(report_id)
    try:
        params = params_from_json(rec.request["check"])
        path = load_toolpath(folder / "toolpath.npz")

        def report(frac: float, stage: str) -> None:
            store.update(report_id, progress=round(0.95 * frac, 3), stage=stage)
            if progress:
                progress(frac, stage)

        result = run_check(path, params, nominal_part(params.part), progress=report)
        rep = summarize(result, report_id, rec.request.get("parameters"))
        rep["filename"] = rec.filename
        if rec.request.get("warnings"):
            rep["warnings"] = rec.request["warnings"]
        write_report_folder(result, rep, folder, files=False)  # CSV and map: on first request
        store.update(
            report_id,
            status="done",
            progress=1.0,
            stage="done",
            verdict=rep["verdict"],
            summary={"verdict": rep["verdict"], **rep["summary"]},
        )
    except MillcertError as exc:
        store.update(
            report_id,
            status="failed",
            stage="failed",
            error={"type": "about:blank", "title": "Check failed", "status": 422, "detail": str(exc)},
        )
    except Exception as exc:  # noqa: BLE001 — any bug must end the job as failed, with its reason
        # the traceback to the log under an id; the job (and so its client) gets the id
        eid = new_error_id()
        log.error("error %s: job %s failed", eid, report_id, exc_info=exc)
        store.update(
            report_id,
            status="failed",
            stage="failed",
            error={
                "type": "about:blank",
                "title": "Internal error",
                "status": 500,
                "error_id": eid,
                "detail": f"the check failed inside the server; its log has the details under error id {eid}",
            },
        )


def warm_up() -> None:
    """Build the default part and run a tiny check, so that numba's kernels are compiled (or
    loaded from their cache) before the first job: the first job is then as fast as the rest."""
    part = nominal_part()
    pts = np.array([[1.0, 1.0, 0.0], [4.0, 1.0, 0.0], [4.0, 2.0, 0.0]])
    path = Toolpath(pts, np.zeros(3, bool), np.full(3, np.nan), np.arange(1, 4), np.zeros(3, bool), reference="tip")
    run_check(path, CheckParams(5.0, grid_step=1.0, window=(0, 0, 6, 4)), part)


def _worker_main(data_dir: str, conn: Connection) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s[%(process)d]: %(message)s")
    store = Store(Path(data_dir))
    warm_up()
    conn.send(("ready", None))
    while True:
        msg = conn.recv()
        if msg is None:
            return
        run_job(store, msg)
        conn.send(("finished", msg))


class _Worker:
    def __init__(self, ctx: SpawnContext, data_dir: Path) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(str(data_dir), child), daemon=True)
        self.proc.start()
        child.close()
        self.ready = False
        self.job: str | None = None
        self.started = 0.0


class WorkerPool:
    def __init__(self, config: PoolConfig, store: Store):
        self.config = config
        self.store = store
        self.ctx = mp.get_context("spawn")  # no fork of a threaded server
        self.queue: deque[str] = deque()
        self.lock = threading.Lock()
        self.events: dict[str, threading.Event] = {}
        self.workers = [_Worker(self.ctx, config.data_dir) for _ in range(config.workers)]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="millcert-dispatcher", daemon=True)

    def start(self) -> None:
        for rid in self.store.recover():
            self.queue.append(rid)
        self._thread.start()

    @property
    def ready(self) -> bool:
        return any(w.ready for w in self.workers)

    def busy(self) -> int:
        with self.lock:
            return len(self.queue) + sum(1 for w in self.workers if w.job)

    def has_room(self) -> bool:
        return self.busy() < self.config.queue_size

    def submit(self, report_id: str) -> threading.Event:
        with self.lock:
            ev = self.events.setdefault(report_id, threading.Event())
            self.queue.append(report_id)
        return ev

    def event(self, report_id: str) -> threading.Event:
        with self.lock:
            return self.events.setdefault(report_id, threading.Event())

    def _finish(self, w: _Worker) -> None:
        rid, w.job = w.job, None
        if rid:
            with self.lock:
                ev = self.events.pop(rid, None)
            if ev:
                ev.set()

    def _replace(self, w: _Worker, reason: str) -> None:
        rid = w.job
        if rid:
            rec = self.store.get(rid)
            if rec and rec.status not in ("done", "failed"):
                self.store.update(
                    rid,
                    status="failed",
                    stage="failed",
                    error={"type": "about:blank", "title": "Worker failed", "status": 500, "detail": reason},
                )
        self._finish(w)
        try:
            w.proc.kill()
        except Exception:  # noqa: BLE001
            pass
        i = self.workers.index(w)
        self.workers[i] = _Worker(self.ctx, self.config.data_dir)

    def _loop(self) -> None:
        while not self._stop.is_set():
            for w in list(self.workers):
                try:
                    while w.conn.poll():
                        kind, _ = w.conn.recv()
                        if kind == "ready":
                            w.ready = True
                        elif kind == "finished":
                            self._finish(w)
                except (EOFError, OSError):
                    pass
                if not w.proc.is_alive():
                    code = w.proc.exitcode
                    why = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                    self._replace(w, f"the worker process computing this job died ({why})")
                    continue
                if w.job and time.time() - w.started > self.config.job_timeout_s:
                    self._replace(w, f"the job took longer than the limit of {self.config.job_timeout_s:g} s")
                    continue
                if w.ready and w.job is None:
                    with self.lock:
                        rid = self.queue.popleft() if self.queue else None
                    if rid:
                        w.job, w.started = rid, time.time()
                        w.conn.send(rid)
            time.sleep(0.02)

    def stop(self) -> None:
        self._stop.set()
        for w in self.workers:
            try:
                w.conn.send(None)
            except Exception:  # noqa: BLE001
                pass
        for w in self.workers:
            w.proc.join(timeout=2)
            if w.proc.is_alive():
                w.proc.kill()
