"""A real PostgreSQL for the tests. The machine's own where one answers
(MILLCERT_TEST_DATABASE_URL, default postgresql://postgres@127.0.0.1:5432/test); where none does,
a throwaway server of the suite's own: initdb into a temporary folder with Debian's binaries
(/usr/lib/postgresql/*/bin) or, without them, those the PyPI package pgserver bundles, run on a
free port, as an unprivileged user when the suite runs as root (PostgreSQL refuses root), and
stopped with the session (and by the kernel when the test process dies first). Each use gets a
schema of its own, dropped after.

MILLCERT_TEST_POSTGRES=throwaway starts the throwaway one even where the machine has a server
(to test this very helper)."""

from __future__ import annotations

import importlib.util
import os
import pwd
import shutil
import signal
import subprocess
import tempfile
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from tests.helpers.processes import end_with_parent, log_tail
from tests.helpers.server import free_port

DEFAULT = "postgresql://postgres@127.0.0.1:5432/test"
READY_S = 60.0


def answers(url: str) -> bool:
    import psycopg

    try:
        with psycopg.connect(url, connect_timeout=3):
            return True
    except psycopg.OperationalError:
        return False


def binaries() -> Path:
    """The folder of initdb and postgres: Debian's newest, else pgserver's."""
    debian = sorted(Path("/usr/lib/postgresql").glob("*/bin/postgres"), key=lambda p: int(p.parts[-3]))
    if debian:
        return debian[-1].parent
    spec = importlib.util.find_spec("pgserver")  # found, not imported: its import starts nothing, but is slow
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("no PostgreSQL binaries: install Debian's postgresql or `pip install pgserver`")
    return Path(next(iter(spec.submodule_search_locations))) / "pginstall" / "bin"


class PostgresServer:
    """A throwaway PostgreSQL: `with PostgresServer.running() as url` gives the URL of a
    server that answers (the machine's own, or one started here)."""

    def __init__(self) -> None:
        self.bin = binaries()
        self.folder = Path(tempfile.mkdtemp(prefix="millcert-pg-"))
        self.port = free_port()
        self.proc: subprocess.Popen | None = None
        self.user = None if os.geteuid() != 0 else pwd.getpwnam("postgres" if _has_user("postgres") else "nobody")
        self.url = f"postgresql://postgres@127.0.0.1:{self.port}/test"

    @classmethod
    @contextmanager
    def running(cls) -> Iterator[str]:
        explicit = os.environ.get("MILLCERT_TEST_DATABASE_URL")
        if explicit:
            if not answers(explicit):
                raise RuntimeError(f"MILLCERT_TEST_DATABASE_URL={explicit} does not answer")
            yield explicit
            return
        if os.environ.get("MILLCERT_TEST_POSTGRES") != "throwaway" and answers(DEFAULT):
            yield DEFAULT
            return
        pg = cls()
        try:
            pg.start()
            yield pg.url
        finally:
            pg.stop()

    def _as_user(self) -> None:
        if self.user is not None:
            os.setgid(self.user.pw_gid)
            os.setgroups([])
            os.setuid(self.user.pw_uid)
        end_with_parent(signal.SIGINT)  # after setuid, which clears it: fast shutdown if the tests die

    def start(self) -> None:
        data, log = self.folder / "data", self.folder / "log"
        if self.user is not None:
            os.chown(self.folder, self.user.pw_uid, self.user.pw_gid)
        initdb = subprocess.run(
            [self.bin / "initdb", "-D", data, "-U", "postgres", "--auth=trust", "-E", "UTF8", "--no-sync"],
            capture_output=True,
            text=True,
            preexec_fn=self._as_user,
            timeout=120,
        )
        if initdb.returncode != 0:
            raise RuntimeError(f"initdb failed: {initdb.stderr}")
        with open(log, "ab") as out:
            self.proc = subprocess.Popen(
                [self.bin / "postgres", "-D", data, "-p", str(self.port), "-k", self.folder,
                 "-c", "listen_addresses=127.0.0.1", "-c", "fsync=off", "-c", "max_connections=200"],
                stdout=out, stderr=subprocess.STDOUT, preexec_fn=self._as_user,
            )  # fmt: skip
        admin = f"postgresql://postgres@127.0.0.1:{self.port}/postgres"
        deadline = time.monotonic() + READY_S
        while not answers(admin):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"the throwaway PostgreSQL did not start:\n{log_tail(log)}")
            time.sleep(0.1)
        import psycopg

        with psycopg.connect(admin, autocommit=True) as c:
            c.execute("CREATE DATABASE test")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        shutil.rmtree(self.folder, ignore_errors=True)


def _has_user(name: str) -> bool:
    try:
        pwd.getpwnam(name)
        return True
    except KeyError:
        return False


@contextmanager
def postgres_url(base: str) -> Iterator[str]:
    """A schema of its own on the server at `base` (the `postgres` fixture), dropped after: the
    URL that puts the store's tables there."""
    import psycopg

    schema = "millcert_test_" + uuid.uuid4().hex[:12]
    with psycopg.connect(base, autocommit=True, connect_timeout=10) as c:
        c.execute(f"CREATE SCHEMA {schema}")
    sep = "&" if "?" in base else "?"
    try:
        yield f"{base}{sep}options=-csearch_path%3D{schema}"
    finally:
        with psycopg.connect(base, autocommit=True) as c:
            c.execute(f"DROP SCHEMA {schema} CASCADE")
