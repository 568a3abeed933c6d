"""Running work in a bounded pool of long-lived worker processes: checks, the files derived
from a report (points.csv, map.png) and reference toolpaths.

Each worker keeps the nominal part and the compiled kernels warm, takes one task at a time
and writes its results (files and database) itself, so that a finished job is saved even
if the service goes down; it exits when the service's process dies. The dispatcher thread
in the service hands queued tasks to idle workers, watches them (death, time limit, memory
limit: the job fails with the reason and a new worker starts), probes the store, feeds the
notifier, and survives any error of the store: a job whose end cannot be written is retried
until it can. Jobs are never lost: the database holds them; the queue in memory is only
their order. Queue slots are reserved before a job is made, so the bound holds under any
pile-up; the API waits on futures, never on a thread.
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import dataclasses
import logging
import multiprocessing as mp
import os
import signal
import threading
import time
import uuid
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.context import SpawnContext
from pathlib import Path
from typing import Any

from service.check.params import CheckLimits
from service.errors import BusyError, StorageError
from service.runtime.dispatchers import DEAD_AFTER_S, INTERRUPTED
from service.runtime.notify import Notifier
from service.runtime.parts import Parts
from service.runtime.storage import Store

log = logging.getLogger("millcert.jobs")
RETENTION_SWEEP_S = 600.0  # how often expired reports are looked for


@dataclass(frozen=True)
class PoolConfig:
    data_dir: Path
    workers: int = 2
    queue_size: int = 16
    job_timeout_s: float = 900.0
    job_memory_bytes: int = CheckLimits().max_memory_bytes  # resident memory of a worker computing a task
    tenant_jobs: int = 0  # queued + running jobs of one tenant (0: only the queue's bound)
    min_free_bytes: int = 64 << 20  # below this free space the store counts as full
    retention_s: float = 0.0  # ended jobs older than this are deleted (0: kept)
    notify_interval_s: float = 0.25
    probe_interval_s: float = 2.0
    dask_scheduler: str | None = None  # tcp://host:port: checks' tiles on that Dask cluster
    database_url: str | None = None  # the store's database (None: the SQLite file in data_dir)
    dead_after_s: float = DEAD_AFTER_S  # another dispatcher silent this long: its jobs are ours
    nominal_cache_dir: Path | None = None  # the nominal heights the workers share; None: data_dir/cache/nominal


@dataclass(frozen=True)
class Task:
    """A unit of work: `kind` check (id: report id), files (id: report id), toolpath (id: the
    key of the kept file; payload: its parameters), batch (id: the batch's; payload: its
    reports, checked in turn)."""

    kind: str
    id: str
    tenant: str = ""
    payload: dict[str, Any] = field(default_factory=dict)


def _die_with_parent(parent: int) -> None:
    """A worker must not outlive the service: it would write to jobs that a restarted
    service has already failed. SIGKILL on the parent's death (Linux), and a watchdog."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        libc.prctl(15, b"millcert-worker")  # PR_SET_NAME: what top and ps -o comm show
    except (OSError, AttributeError):
        pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(3)

    if os.getppid() != parent:
        os._exit(3)
    threading.Thread(target=watch, name="millcert-parent-watch", daemon=True).start()


WORKER_NICENESS = 5  # computing yields the CPU to the API process: /healthz answers under load


def _worker_main(
    data_dir: str,
    parent: int,
    conn: Connection,
    dask_scheduler: str | None = None,
    database_url: str | None = None,
    nominal_cache_dir: str | None = None,
) -> None:
    _die_with_parent(parent)
    try:
        os.nice(WORKER_NICENESS)
    except OSError:
        pass
    # what a worker computes with, imported here: the API process never loads the part's kernels
    conn.send(("preparing", None, "loading OpenCascade and the checking code"))
    from service.runtime.work import nominal_cache, run_task, warm_up

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s[%(process)d]: %(message)s")
    store = Store(Path(data_dir), database_url)
    cache = nominal_cache(Path(nominal_cache_dir) if nominal_cache_dir else store.root / "cache" / "nominal")
    warm_up(lambda stage: conn.send(("preparing", None, stage)))
    engine = None
    if dask_scheduler:  # connected at the first check (a scheduler down now is that check's failure)
        from service.check.engines import DaskTiles

        engine = DaskTiles(dask_scheduler, cache_dir=cache.folder)
    conn.send(("ready", None, None))
    while True:
        task = conn.recv()
        if task is None:
            return

        def on_item(rid: str, t: Task = task) -> None:
            conn.send(("item", t.id, rid))

        try:
            error = run_task(store, task, on_item, engine, cache)
        except Exception as exc:  # noqa: BLE001 — the worker lives on; the dispatcher records the failure
            log.error("task %s %s: its end could not be recorded", task.kind, task.id, exc_info=exc)
            error = {"title": "Storage fault", "status": 503, "detail": str(StorageError("io"))}
            if isinstance(exc, StorageError):  # full: 507, until space is freed; read-only or failing: 503
                error["status"] = 507 if exc.kind == "full" else 503
                error["detail"] = f"{exc}: the job's results could not be saved"
        conn.send(("finished", task.id, error))


class _Worker:
    def __init__(self, ctx: SpawnContext, config: PoolConfig) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(
            target=_worker_main,
            args=(
                str(config.data_dir),
                os.getpid(),
                child,
                config.dask_scheduler,
                config.database_url,
                str(config.nominal_cache_dir) if config.nominal_cache_dir else None,
            ),
            daemon=True,
        )
        self.proc.start()
        child.close()
        self.ready = False
        self.stage = "starting its process"  # what it prepares until ready
        self.stage_since = self.born = time.time()
        self.task: Task | None = None
        self.started = 0.0  # when the task (a batch: its current check) started
        self.item: str | None = None  # a batch's check in progress

    def rss(self) -> int:
        try:
            with open(f"/proc/{self.proc.pid}/statm") as f:
                return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            return 0


class WorkerPool:
    def __init__(self, config: PoolConfig, store: Store, notifier: Notifier | None = None):
        self.config = config
        self.store = store
        self.notifier = notifier or Notifier()
        self.ctx = mp.get_context("spawn")  # no fork of a threaded server
        self.lock = threading.Lock()
        self.queue: deque[Task] = deque()
        self.futures: dict[str, cf.Future[dict | None]] = {}  # queued or running tasks by id
        self.tenants: dict[str, str] = {}  # their tenants
        self.reserved: dict[int, str] = {}  # slot → tenant, between reserve() and submit()
        self._slots = 0
        self.pending_failures: dict[str, dict] = {}  # job ends not yet written (store faults)
        self.stop_requests: set[str] = set()  # jobs cancelled whose workers the dispatcher stops
        self.storage_error: StorageError | None = None
        self.instance = uuid.uuid4().hex  # this dispatcher, the owner of the jobs it queues
        self.workers = [_Worker(self.ctx, config) for _ in range(config.workers)]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="millcert-dispatcher", daemon=True)

    def start(self) -> None:
        self.store.sweep()
        Parts(self.store).sweep()
        self.store.beat(self.instance)
        self._adopt()
        self._probe()
        self._thread.start()

    def _adopt(self) -> None:
        """The jobs of dispatchers gone (a killed service, another API process that stopped):
        their running ones fail with the reason, their queued ones are queued here."""
        for rid, tenant in self.store.adopt(self.instance, self.config.dead_after_s):
            self._enqueue(Task("check", rid, tenant))

    def _ended_elsewhere(self) -> None:
        """A job cancelled or deleted through another API process, or failed by a dispatcher
        that counted this one dead (a process frozen past DEAD_AFTER_S, then woken): its worker
        here stops. (A job its own worker ended is not: only an adopter writes INTERRUPTED.)"""
        running = {w.item or w.task.id: w for w in self.workers if w.task is not None and w.task.kind == "check"}
        running.update({w.item: w for w in self.workers if w.item is not None})
        if not running:
            return
        states = self.store.statuses(list(running))
        for rid, w in running.items():
            state = states.get(rid)
            if w.task is None:
                continue
            if state in (None, "cancelled"):
                self._replace(w, "cancelled on request")
            elif state == "failed" and self._interrupted(rid):
                self._replace(w, "taken over: another dispatcher counted this one gone")

    def _interrupted(self, report_id: str) -> bool:
        """Failed by an adopter (storage.Store.adopt), not by its own worker."""
        rec = self.store.get(report_id)
        return rec is not None and (rec.error or {}).get("title") == INTERRUPTED

    # --- what the API asks -------------------------------------------------------------------

    @property
    def ready(self) -> bool:
        return any(w.ready for w in self.workers)

    def preparing(self) -> list[dict[str, Any]]:
        """What each worker not yet ready is doing, and for how long (s)."""
        now = time.time()
        return [
            {"worker": i, "stage": w.stage, "for_s": round(now - w.stage_since, 1),
             "since_start_s": round(now - w.born, 1)}
            for i, w in enumerate(self.workers)
            if not w.ready
        ]  # fmt: skip

    def busy(self) -> int:
        with self.lock:
            return len(self.futures) + len(self.reserved)

    def reserve(self, tenant: str = "") -> int:
        """A slot for one task, taken at once (raises BusyError when the queue, or the tenant's
        share of it, is full); give it to `submit`, or back with `release`."""
        with self.lock:
            if len(self.futures) + len(self.reserved) >= self.config.queue_size:
                raise BusyError("queue", "the job queue is full; try again shortly", retry_after=5)
            limit = self.config.tenant_jobs
            if limit:
                mine = sum(1 for t in self.tenants.values() if t == tenant)
                mine += sum(1 for t in self.reserved.values() if t == tenant)
                if mine >= limit:
                    raise BusyError("tenant", f"{limit} jobs of yours are queued or running already", retry_after=10)
            self._slots += 1
            self.reserved[self._slots] = tenant
            return self._slots

    def release(self, slot: int) -> None:
        with self.lock:
            self.reserved.pop(slot, None)

    def submit(self, task: Task, slot: int | None = None) -> cf.Future[dict | None]:
        """Queue a task (in a reserved slot); its future ends with None or the error of the
        task. A task whose id is already queued or running is not queued twice."""
        with self.lock:
            if slot is not None:
                self.reserved.pop(slot, None)
            return self._enqueue_locked(task)

    def _enqueue(self, task: Task) -> cf.Future[dict | None]:
        with self.lock:
            return self._enqueue_locked(task)

    def _enqueue_locked(self, task: Task) -> cf.Future[dict | None]:
        if task.id in self.futures:
            return self.futures[task.id]
        fut: cf.Future[dict | None] = cf.Future()
        self.futures[task.id] = fut
        self.tenants[task.id] = task.tenant
        self.queue.append(task)
        return fut

    def active(self, task_id: str) -> cf.Future[dict | None] | None:
        with self.lock:
            return self.futures.get(task_id)

    def cancel(self, report_id: str) -> bool:
        """Cancel a queued or running job: it ends `cancelled`; a running one's worker is
        stopped. False when the job had ended."""
        if not self.store.cancel(report_id):
            return False
        with self.lock:
            queued = [t for t in self.queue if t.id == report_id]
            for t in queued:
                self.queue.remove(t)
        if queued:
            self._resolve(report_id, {"title": "Cancelled", "status": 409, "detail": "cancelled on request"})
        # a running one's worker is stopped by the dispatcher, which alone hands workers their
        # tasks (stopped from this thread, a worker could be given the next task as it goes)
        with self.lock:
            self.stop_requests.add(report_id)
        return True

    def _stop_cancelled(self) -> None:
        """The workers of the jobs cancelled since the last round stopped (alone, or a batch's
        check): the dispatcher's part of `cancel`."""
        with self.lock:
            wanted, self.stop_requests = self.stop_requests, set()
        for w in list(self.workers):
            if w.task is not None and ({w.task.id, w.item} & wanted):
                self._replace(w, "cancelled on request")

    # --- the dispatcher ----------------------------------------------------------------------

    def _resolve(self, task_id: str, error: dict | None) -> None:
        with self.lock:
            fut = self.futures.pop(task_id, None)
            self.tenants.pop(task_id, None)
        if fut is not None and not fut.done():
            fut.set_result(error)

    def _fail_job(self, task: Task, title: str, detail: str, status: int = 500) -> None:
        """Record a job's failure; kept to retry while the store cannot be written."""
        if task.kind == "batch" and task.payload.get("item"):
            task = Task("check", task.payload["item"], task.tenant)
        if task.kind != "check":
            return
        try:
            self.store.fail(task.id, title, detail, status)
            self.pending_failures.pop(task.id, None)
        except StorageError:
            self.pending_failures[task.id] = {"title": title, "detail": detail, "status": status}

    def _replace(self, w: _Worker, reason: str) -> None:
        task, w.task, item, w.item = w.task, None, w.item, None
        log.warning("worker %s stopped: %s%s", w.proc.pid, reason, f" (task {task.kind} {task.id})" if task else "")
        try:
            w.proc.kill()
        except Exception:  # noqa: BLE001
            pass
        if task is not None:
            # a batch: the check it was on fails with the reason, the batch goes on with the rest
            failed = task if item is None else dataclasses.replace(task, payload={**task.payload, "item": item})
            self._fail_job(failed, "Worker failed", reason)
            self._resolve(task.id, {"title": "Worker failed", "status": 500, "detail": reason})
            if task.kind == "batch" and item is not None and not self._stop.is_set():
                self._enqueue(task)
        self.workers[self.workers.index(w)] = _Worker(self.ctx, self.config)

    def _receive(self, w: _Worker) -> None:
        while w.conn.poll():
            kind, task_id, error = w.conn.recv()
            if kind == "ready":
                first = not self.ready
                w.ready = True
                log.info("worker %d ready (%.1f s)%s", w.proc.pid, time.time() - w.born, ": checks run" * first)
            elif kind == "preparing":
                w.stage, w.stage_since = error, time.time()
                log.info("worker %d: %s", w.proc.pid, error)
            elif kind == "item" and w.task is not None and w.task.id == task_id:
                w.item, w.started = error, time.time()  # a batch's next check: its own time limit
            elif kind == "finished" and w.task is not None and w.task.id == task_id:
                task, w.task, w.item = w.task, None, None
                if error is not None and error.get("title") == "Storage fault":  # its end still to be written
                    self._fail_job(task, error["title"], error["detail"], error["status"])
                self._resolve(task_id, error)

    def _watch(self, w: _Worker, now: float) -> None:
        try:
            self._receive(w)
        except (EOFError, OSError):
            pass
        if not w.proc.is_alive():
            code = w.proc.exitcode
            why = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
            self._replace(w, f"the worker process computing this job died ({why})")
        elif w.task is not None and now - w.started > self.config.job_timeout_s:
            self._replace(w, f"the job took longer than the limit of {self.config.job_timeout_s:g} s")
        elif w.task is not None and w.rss() > self.config.job_memory_bytes:
            self._replace(
                w,
                f"the job needed more than the memory limit of {self.config.job_memory_bytes / 2**30:.1f} GiB "
                "(MILLCERT_JOB_MEMORY_BYTES): use a coarser grid_step or a smaller region",
            )
        elif w.ready and w.task is None:
            with self.lock:
                task = self.queue.popleft() if self.queue else None
            if task is not None:
                w.task, w.started = task, now
                w.conn.send(task)

    def _probe(self) -> None:
        try:
            self.store.probe(self.config.min_free_bytes)
            if self.storage_error is not None:
                log.warning("storage: writable again")
            self.storage_error = None
        except StorageError as exc:
            if self.storage_error is None:
                log.error("storage: %s", exc)
            self.storage_error = exc

    def _notify(self, since: float) -> float:
        if not self.notifier.followed():
            return time.time()
        self.notifier.polled_at = time.time()
        changed = self.store.changed_since(since)
        for rec in changed:
            self.notifier.publish(rec)
        return max([since] + [r.updated for r in changed])

    def _loop(self) -> None:
        last_notify = last_probe = last_sweep = 0.0
        since = time.time() - 1.0
        while not self._stop.is_set():
            now = time.time()
            try:
                self._stop_cancelled()
                for w in list(self.workers):
                    self._watch(w, now)
                if now - last_notify >= self.config.notify_interval_s:
                    last_notify = now
                    since = self._notify(since)
                if now - last_probe >= self.config.probe_interval_s:
                    last_probe = now
                    self._probe()
                    self.store.beat(self.instance)
                    self._adopt()
                    self._ended_elsewhere()
                    for rid, f in list(self.pending_failures.items()):
                        self._fail_job(Task("check", rid), f["title"], f["detail"], f["status"])
                if self.config.retention_s and now - last_sweep >= min(RETENTION_SWEEP_S, self.config.retention_s / 2):
                    last_sweep = now
                    for rid in self.store.expired(now - self.config.retention_s):
                        if self.active(rid) is None:  # not while its files are being made
                            self.store.delete(rid)
                    for bid in self.store.expired_batches(now - self.config.retention_s):
                        self.store.delete_batch(bid)  # its reports went by their own age
            except StorageError as exc:
                self.storage_error = exc
            except Exception:  # noqa: BLE001 — the dispatcher must outlive any bug of a round
                log.exception("dispatcher: a round failed; going on")
                time.sleep(0.5)
            time.sleep(0.02)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        try:
            self.store.leave(self.instance)  # its queued jobs: another dispatcher's at once
        except StorageError:
            pass
        for w in self.workers:
            try:
                w.conn.send(None)
            except Exception:  # noqa: BLE001
                pass
        for w in self.workers:
            w.proc.join(timeout=2)
            if w.proc.is_alive():
                w.proc.kill()
