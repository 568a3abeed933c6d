"""A real millcert server over HTTP: `millcert serve` started in a subprocess on a free port
with its own data folder, stopped (or killed) by the tests and the load benchmark; and
`Servers`, which shares one running server between the tests that ask for the same settings.

A server ends with the process that started it, however that ends: it is a session of its own
(a signal to the test's process group does not reach it half-way), it gets SIGTERM when its
parent dies (PR_SET_PDEATHSIG), and its workers die with it (service.runtime.jobs)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

from tests.helpers.processes import end_with_parent, log_tail

# what a client says to have a small job's report in the POST's answer (201) instead of a job (202)
WAIT = {"Prefer": "wait=120"}
READY_S = 240.0  # a cold start compiles numba's kernels once per machine: minutes, then seconds


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, data_dir: Path, **env):
        self.data_dir = Path(data_dir)
        self.port = free_port()
        self.env = {
            **os.environ,
            "MILLCERT_DATA_DIR": str(data_dir),
            "MILLCERT_PORT": str(self.port),
            **{f"MILLCERT_{k.upper()}": str(v) for k, v in env.items()},
        }
        self.proc: subprocess.Popen | None = None
        self.url = f"http://127.0.0.1:{self.port}"
        self.log_path = self.data_dir.parent / f"server-{self.port}.log"

    def start(self, timeout: float = READY_S, until: str = "/readyz") -> Server:
        """Started and ready (`until` answers 200: /readyz, or /healthz for a server whose
        workers may still be preparing), or stopped and RuntimeError saying why, with the end of
        its log."""
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "api.cli", "serve"],
            env=self.env,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            preexec_fn=end_with_parent,
        )
        deadline, wait, why = time.monotonic() + timeout, 0.05, "no answer"
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                self.log.close()
                raise RuntimeError(
                    f"server exited with {self.proc.returncode} before it was ready:\n{log_tail(self.log_path)}"
                )
            try:
                r = httpx.get(self.url + until, timeout=2)
                if r.status_code == 200:
                    return self
                why = r.text[:300]
            except httpx.HTTPError as exc:
                why = repr(exc)
            time.sleep(wait)
            wait = min(wait * 1.5, 0.5)
        self.stop()
        raise RuntimeError(f"server not ready within {timeout:.0f} s ({until}: {why}):\n{log_tail(self.log_path)}")

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, sig: int = signal.SIGTERM) -> None:
        """The server and everything of its session ended (a worker it left, too)."""
        if self.proc is None:
            return
        if self.proc.poll() is None:
            _signal_group(self.proc.pid, signal.SIGCONT)  # a test may have stopped it
            _signal_group(self.proc.pid, sig)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                _signal_group(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        _signal_group(self.proc.pid, signal.SIGKILL)  # a worker that outlived it
        if not self.log.closed:
            self.log.close()

    def __enter__(self) -> Server:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def children(self, name: str = "millcert-worker") -> list[int]:
        """The server's worker processes (or, by name, its millcert-reader processes)."""
        out = []
        for p in Path("/proc").iterdir():
            if not p.name.isdigit():
                continue
            try:
                stat = (p / "stat").read_text().rsplit(")", 1)[1].split()
                comm = (p / "comm").read_text().strip()
            except OSError:
                continue
            if self.proc is not None and int(stat[1]) == self.proc.pid and comm == name:
                out.append(int(p.name))
        return out

    def client(self, **kwargs) -> httpx.Client:
        """A client that waits for small jobs (Prefer: wait), as a pipeline that wants the report
        in the answer does; headers= replaces that."""
        return httpx.Client(base_url=self.url, timeout=120, **{"headers": WAIT, **kwargs})


def _signal_group(pgid: int, sig: int) -> None:
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):
        pass


class Servers:
    """One running server per settings, shared by the tests that ask for the same ones
    (tests that do not change what the others see: no kill, no restart, no token), all stopped
    at the end of the session. Every server shares one nominal-cache folder: a grid's nominal
    heights are computed once for the whole suite."""

    def __init__(self, root: Path, cache_dir: Path):
        self.root, self.cache_dir = root, cache_dir
        self.running: dict[tuple, Server] = {}

    def get(self, **settings) -> Server:
        key = tuple(sorted(settings.items()))
        s = self.running.get(key)
        if s is None or not s.alive():
            if s is not None:
                s.stop()
            data = self.root / f"shared-{len(self.running)}-{time.monotonic_ns()}" / "data"
            s = Server(data, nominal_cache_dir=self.cache_dir, **settings).start()
            self.running[key] = s
        return s

    def new(self, data_dir: Path, **settings) -> Server:
        """A server of the test's own (not started), with the shared cache."""
        return Server(data_dir, nominal_cache_dir=self.cache_dir, **settings)

    def close(self) -> None:
        for s in self.running.values():
            s.stop()
        self.running.clear()


def wait_done(client: httpx.Client, location: str, timeout: float = 300) -> dict:
    """The job's body once it ended (done or failed)."""
    deadline, wait = time.monotonic() + timeout, 0.05
    while time.monotonic() < deadline:
        r = client.get(location)
        assert r.status_code == 200, r.text
        body = r.json()
        if body["status"] in ("done", "failed"):
            return body
        time.sleep(wait)
        wait = min(wait * 1.5, 0.5)
    raise AssertionError(f"job {location} did not end within {timeout:.0f} s")


def csrf_of(client: httpx.Client) -> str:
    """The CSRF token of the web page's forms (its cookie stays in the client)."""
    page = client.get("/").text
    at = page.index('name="csrf" value="') + len('name="csrf" value="')
    return page[at : page.index('"', at)]
