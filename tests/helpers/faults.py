"""Helpers of the hardening tests: a small tmpfs to fill or make read-only (root only: CI runs
as root), a disk filled to the last byte, a stopped worker, a long job."""

import os
import signal
import subprocess
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

from tests.helpers.http import flat_zigzag_gcode


def need_root() -> None:
    if os.geteuid() != 0:
        if os.environ.get("CI"):
            raise RuntimeError("CI runs as root: the storage-fault tests mount a tmpfs")
        pytest.skip("mounting a tmpfs needs root")


@contextmanager
def tmpfs(size_mb: int):
    """A fresh tmpfs of `size_mb` MiB, unmounted afterwards."""
    need_root()
    d = Path(tempfile.mkdtemp(prefix="millcert-tmpfs-"))
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_mb}m", "tmpfs", str(d)], check=True)
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)
        d.rmdir()


def remount(d: Path, mode: str) -> None:
    """Remount the tmpfs `ro` or `rw` (retried: a connection open at that instant makes it busy)."""
    for _ in range(100):
        if subprocess.run(["mount", "-o", f"remount,{mode}", str(d)], capture_output=True).returncode == 0:
            return
        time.sleep(0.05)
    raise RuntimeError(f"could not remount {d} {mode}")


@contextmanager
def full_disk(d: Path):
    """The file system of `d` filled to its last byte while the block runs."""
    filler = d / "filler"
    chunk = b"\0" * (1 << 20)
    with open(filler, "wb", buffering=0) as f:
        try:
            while True:
                f.write(chunk)
        except OSError:
            pass
        try:
            while True:
                f.write(b"\0" * 4096)
        except OSError:
            pass
    try:
        yield
    finally:
        filler.unlink()


@contextmanager
def stopped(pids: list[int]):
    """Processes stopped (SIGSTOP) while the block runs, then continued."""
    for p in pids:
        os.kill(p, signal.SIGSTOP)
    try:
        yield
    finally:
        for p in pids:
            os.kill(p, signal.SIGCONT)


def long_job(c: httpx.Client) -> str:
    """A job queued for a worker (202): a whole-part check on a fine grid."""
    r = c.post("/v1/reports", params={"tool_radius": 5, "grid_step": 0.1}, content=flat_zigzag_gcode())
    assert r.status_code == 202, r.text
    return r.json()["id"]


def wait_for(predicate, timeout: float = 60.0, every: float = 0.2):
    """The first true value of predicate() within timeout, else AssertionError."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        value = predicate()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"not within {timeout} s")


def status_of(c: httpx.Client, rid: str) -> str:
    return c.get(f"/v1/reports/{rid}").json().get("status", "")
