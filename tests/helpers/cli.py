"""The `millcert` command line run in the test's own process (`api.cli.main`): what a
subprocess would print and return, without a new interpreter building the part again. One
test (tests/api/test_cli.py) runs it as a real subprocess."""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Run:
    returncode: int
    stdout: str
    stderr: str


@contextlib.contextmanager
def settings_env(**env: str) -> Iterator[None]:
    """MILLCERT_* variables set while the block runs, the settings read afresh."""
    from api.settings import get_settings

    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    get_settings.cache_clear()
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        get_settings.cache_clear()


def millcert(*args: str | Path, data: Path | None = None, database_url: str | None = None) -> Run:
    """`millcert ARGS` with MILLCERT_DATA_DIR=data and MILLCERT_DATABASE_URL (when given): its exit
    code and output."""
    from api.cli import main

    out, err = io.StringIO(), io.StringIO()
    env = {"MILLCERT_DATA_DIR": str(data)} if data is not None else {}
    if database_url is not None:
        env["MILLCERT_DATABASE_URL"] = database_url
    with settings_env(**env), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse's refusals
            code = exc.code if isinstance(exc.code, int) else 2
    return Run(code, out.getvalue(), err.getvalue())


def make_token(data: Path, name: str, tenant: str, scopes: str = "read,submit", database_url: str | None = None) -> str:
    """A new API token in the store of the data folder (or of its database): its secret."""
    out = millcert(
        "token", "create", "--name", name, "--tenant", tenant, "--scopes", scopes, data=data, database_url=database_url
    )
    assert out.returncode == 0, out.stderr
    secret = out.stdout.strip().splitlines()[-1]
    assert secret.startswith("mct_")
    return secret
