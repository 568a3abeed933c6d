"""Processes the tests start, ended with the test process however it ends: a session of their
own (a signal to the test's process group does not reach them half-way) and a signal when
their parent dies (PR_SET_PDEATHSIG, Linux), so that a killed run leaves no orphan."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
from pathlib import Path

PR_SET_PDEATHSIG = 1
_prctl = ctypes.CDLL("libc.so.6", use_errno=True).prctl  # looked up here: a forked child only calls it


def end_with_parent(sig: int = signal.SIGTERM) -> None:
    """In a child before exec: a new session, and `sig` when the parent dies."""
    os.setsid()
    _prctl(PR_SET_PDEATHSIG, sig)


def run(args, timeout: float = 600, **kwargs) -> subprocess.CompletedProcess:
    """subprocess.run with its output captured as text, ended with the tests (and at `timeout`)."""
    kwargs.setdefault("capture_output", True)
    kwargs.setdefault("text", True)
    return subprocess.run(args, timeout=timeout, preexec_fn=end_with_parent, **kwargs)


def log_tail(path: Path, lines: int = 25) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"
