"""Reading what users upload, off the API process: a few long-lived reader processes read,
detect, expand and estimate a toolpath file (service.check.admission), or unpack a batch's
archive and read each of its files, and leave each parsed toolpath beside its upload in a
folder the store stages (Store.stage), which the API then makes a job of whole. The API process
only streams bytes to disk and waits on futures.

Each reader runs at a lower priority than the API, its address space capped (RLIMIT_AS) and
its resident memory watched, each read timed: a file that makes its reader run out of time or
memory is refused with the limit it met (LimitError: 422), and the reader is replaced. The
queue of reads is bounded (BusyError: 503). A reader that dies on a file fails that read, not
the service."""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import logging
import multiprocessing as mp
import os
import shutil
import signal
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from service.errors import BusyError, LimitError, MillcertError, new_error_id

log = logging.getLogger("millcert.readers")
READER_NICENESS = 10  # below the API (0) and the workers (5): a pile of uploads never starves them


@dataclass(frozen=True)
class ReaderConfig:
    readers: int = 2
    memory_bytes: int = 2 << 30  # address space of a reader (its resident memory is held to it too)
    timeout_s: float = 60.0  # one file's reading
    queue_size: int = 64  # reads waiting or running before BusyError


@dataclass(frozen=True)
class ReadTask:
    """What to read: `kind` toolpath (folder: the stage holding upload.bin) or archive (folder's
    upload.bin is a zip; each file read into a stage of its own under the folder), `request` the
    CheckRequest's fields, `limits` the reader's and the check's (dicts of their fields)."""

    kind: str
    folder: str
    request: dict[str, Any]
    limits: dict[str, dict[str, Any]]
    archive: dict[str, int] = field(default_factory=dict)  # max_files, max_bytes, max_file_bytes
    model: dict[str, Any] | None = None  # the customer's part the request names (Parts.model)


# --- in a reader process ----------------------------------------------------------------------


def read_task(task: ReadTask, starting: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The reading itself (in a reader, or in-process for the command line): a toolpath's
    {request, grid_points, points}, toolpath.npz written beside its upload; an archive's
    {items: [{name, folder, request, grid_points, points} or {name, error}]}, `starting` told
    the name of each of its files as its reading starts (each file has the time of one)."""
    from service.check.admission import admit
    from service.check.params import CheckLimits, CheckRequest
    from service.runtime.files import write_atomic
    from service.runtime.stored_toolpath import toolpath_bytes
    from service.toolpath.model import Limits

    req = CheckRequest(**task.request)
    limits = Limits(**task.limits["toolpath"])
    check_limits = CheckLimits(**task.limits["check"])
    folder = Path(task.folder)

    def one(stage: Path) -> dict[str, Any]:
        path, request_doc, n_grid = admit((stage / "upload.bin").read_bytes(), req, limits, check_limits, task.model)
        write_atomic(stage / "toolpath.npz", toolpath_bytes(path), fsync_dir=False)
        return {"request": request_doc, "grid_points": n_grid, "points": len(path)}

    if task.kind == "toolpath":
        return one(folder)
    if task.kind != "archive":
        raise ValueError(f"unknown read {task.kind!r}")
    from service.runtime.batches import unpack_zip

    a = task.archive
    files = unpack_zip(folder / "upload.bin", folder, a["max_files"], a["max_bytes"], a["max_file_bytes"])
    items: list[dict[str, Any]] = []
    for name, stage in files:
        if starting is not None:
            starting(name)
        try:
            items.append({"name": name, "folder": str(stage), **one(stage)})
        except MillcertError as exc:
            shutil.rmtree(stage, ignore_errors=True)
            items.append({"name": name, "error": exc})
    return {"items": items}


def _reader_main(parent: int, conn: Connection, memory_bytes: int) -> None:
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: not outliving the service
        libc.prctl(15, b"millcert-reader")  # PR_SET_NAME: what top and ps -o comm show
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:
        os._exit(3)
    try:
        os.nice(READER_NICENESS)
    except OSError:
        pass
    import resource

    try:
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    except (ValueError, OSError):
        pass
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s[%(process)d]: %(message)s")
    import service.check.admission  # noqa: F401 — loaded before the first file, not while it waits

    conn.send(("ready", None))
    while True:
        task = conn.recv()
        if task is None:
            return
        try:
            conn.send(("done", read_task(task, lambda name: conn.send(("file", name)))))
        except MillcertError as exc:
            conn.send(("error", exc))
        except MemoryError:
            conn.send(("error", _over_memory(memory_bytes)))
        except OSError as exc:  # its stage could not be written: the store's fault (full, read-only)
            from service.runtime.database import fault

            conn.send(("error", fault(exc)))
        except Exception as exc:  # noqa: BLE001 — a bug: logged under an id, the reader lives on
            eid = new_error_id()
            log.error("error %s: reading %s failed", eid, task.kind, exc_info=exc)
            conn.send(("failed", eid))


def _over_memory(memory_bytes: int) -> LimitError:
    return LimitError(
        "read_memory_bytes",
        f"reading this file needed more than {memory_bytes / 2**30:.1f} GiB (MILLCERT_READ_MEMORY_BYTES)",
    )


class ReadFailed(Exception):
    """A read that failed inside its reader (a bug there): .error_id names it in the log."""

    def __init__(self, error_id: str):
        self.error_id = error_id
        super().__init__(f"the file could not be read: error id {error_id}")


# --- in the API process -----------------------------------------------------------------------


class _Reader:
    def __init__(self, ctx: Any, config: ReaderConfig) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_reader_main, args=(os.getpid(), child, config.memory_bytes), daemon=True)
        self.proc.start()
        child.close()
        self.ready = False
        self.task: tuple[ReadTask, cf.Future[dict[str, Any]]] | None = None
        self.started = 0.0  # when its task, or the file of an archive it is on, started
        self.file = ""  # that file's name

    def rss(self) -> int:
        try:
            with open(f"/proc/{self.proc.pid}/statm") as f:
                return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            return 0


class ReaderPool:
    """The reader processes and their queue: `submit` a ReadTask, await its future (the read's
    result, or the MillcertError that refuses the file)."""

    def __init__(self, config: ReaderConfig = ReaderConfig()):
        self.config = config
        self.ctx = mp.get_context("spawn")
        self.lock = threading.Lock()
        self.queue: deque[tuple[ReadTask, cf.Future[dict[str, Any]]]] = deque()
        self.readers: list[_Reader] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="millcert-readers", daemon=True)

    def start(self) -> None:
        self.readers = [_Reader(self.ctx, self.config) for _ in range(self.config.readers)]
        self._thread.start()

    @property
    def ready(self) -> bool:
        return any(r.ready for r in self.readers)

    def submit(self, task: ReadTask) -> cf.Future[dict[str, Any]]:
        with self.lock:
            running = sum(1 for r in self.readers if r.task is not None)
            if len(self.queue) + running >= self.config.queue_size:
                raise BusyError("readers", "too many files are being read; try again shortly", retry_after=5)
            fut: cf.Future[dict[str, Any]] = cf.Future()
            self.queue.append((task, fut))
        return fut

    def _replace(self, r: _Reader, error: BaseException | None) -> None:
        if r.task is not None and error is not None:
            _settle(r.task[1], error=error)
        r.task = None
        try:
            r.proc.kill()
        except Exception:  # noqa: BLE001
            pass
        if not self._stop.is_set():
            self.readers[self.readers.index(r)] = _Reader(self.ctx, self.config)

    def _watch(self, r: _Reader, now: float) -> None:
        try:
            while r.conn.poll():
                kind, value = r.conn.recv()
                if kind == "ready":
                    r.ready = True
                    continue
                if r.task is None:
                    continue
                if kind == "file":
                    r.file, r.started = value, time.time()
                    continue
                _task, fut = r.task
                r.task = None
                if kind == "done":
                    _settle(fut, result=value)
                elif kind == "error":
                    _settle(fut, error=value)
                else:
                    _settle(fut, error=ReadFailed(value))
        except (EOFError, OSError):
            pass
        c = self.config
        if not r.proc.is_alive():
            code = r.proc.exitcode
            log.warning("reader %s died (%s)", r.proc.pid, code)
            # most likely what the file asked of it (the kernel's OOM killer, the address-space cap)
            self._replace(r, _over_memory(c.memory_bytes))
        elif r.task is not None and now - r.started > c.timeout_s:
            what = f"reading {r.file}" if r.file else "reading this file"
            self._replace(r, LimitError("read_timeout_s", f"{what} took longer than {c.timeout_s:g} s"))
        elif r.task is not None and r.rss() > c.memory_bytes:
            self._replace(r, _over_memory(c.memory_bytes))
        elif r.ready and r.task is None:
            with self.lock:
                item = self.queue.popleft() if self.queue else None
            if item is not None:
                if item[1].set_running_or_notify_cancel():
                    r.task, r.started, r.file = item, now, ""
                    r.conn.send(item[0])

    def _loop(self) -> None:
        while not self._stop.is_set():
            now = time.time()
            for r in list(self.readers):
                try:
                    self._watch(r, now)
                except Exception:  # noqa: BLE001 — the pool must outlive any bug of a round
                    log.exception("readers: a round failed; going on")
            time.sleep(0.01)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        with self.lock:
            waiting, self.queue = list(self.queue), deque()
        for _, fut in waiting:
            _settle(fut, error=BusyError("readers", "the service is stopping", retry_after=5))
        for r in self.readers:
            try:
                r.conn.send(None)
            except Exception:  # noqa: BLE001
                pass
        for r in self.readers:
            r.proc.join(timeout=2)
            if r.proc.is_alive():
                r.proc.kill()


def _settle(
    fut: cf.Future[dict[str, Any]], result: dict[str, Any] | None = None, error: BaseException | None = None
) -> None:
    if fut.done():
        return
    if error is not None:
        fut.set_exception(error)
    else:
        fut.set_result(result or {})
