"""A real millcert server over HTTP: `millcert serve` started in a subprocess on a free port
with its own data folder, stopped (or killed) by the tests and the load benchmark."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, data_dir: Path, **env):
        self.data_dir = data_dir
        self.port = free_port()
        self.env = {
            **os.environ,
            "MILLCERT_DATA_DIR": str(data_dir),
            "MILLCERT_PORT": str(self.port),
            **{f"MILLCERT_{k.upper()}": str(v) for k, v in env.items()},
        }
        self.proc = None
        self.url = f"http://127.0.0.1:{self.port}"

    def start(self, timeout: float = 240) -> "Server":
        self.log = open(self.data_dir.parent / f"server-{self.port}.log", "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "api.cli", "serve"],
            env=self.env,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        t0 = time.time()
        while time.time() - t0 < timeout:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}")
            try:
                if httpx.get(self.url + "/readyz", timeout=2).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.3)
        raise RuntimeError("server did not become ready")

    def stop(self, sig=signal.SIGTERM) -> None:
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self.log.close()

    def children(self) -> list[int]:
        """Worker processes (multiprocessing spawn children) of the server."""
        out = []
        for p in Path("/proc").iterdir():
            if not p.name.isdigit():
                continue
            try:
                stat = (p / "stat").read_text().rsplit(")", 1)[1].split()
                cmd = (p / "cmdline").read_bytes()
            except OSError:
                continue
            if int(stat[1]) == self.proc.pid and b"spawn_main" in cmd:
                out.append(int(p.name))
        return out

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=120)


def wait_done(client: httpx.Client, location: str, timeout: float = 300) -> dict:
    t0 = time.time()
    while time.time() - t0 < timeout:
        r = client.get(location)
        assert r.status_code == 200
        body = r.json()
        if body["status"] in ("done", "failed"):
            return body
        time.sleep(0.3)
    raise AssertionError("job did not end")


def csrf_of(client: httpx.Client) -> str:
    """The CSRF token of the web page's forms (its cookie stays in the client)."""
    page = client.get("/").text
    at = page.index('name="csrf" value="') + len('name="csrf" value="')
    return page[at : page.index('"', at)]
