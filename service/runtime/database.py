"""The store's database: an embedded SQLite file by default (rollback journal, safe across the
service and its worker processes), or PostgreSQL (`MILLCERT_DATABASE_URL=postgresql://…`,
psycopg 3, its schema made by Alembic) for many API processes on one store. One connection
per operation, always closed; every fault of the database or the file system comes out as a
StorageError (full | read-only | io) without paths or exception text, so that the store works
again once the fault is gone."""

from __future__ import annotations

import errno
import logging
import shutil
import sqlite3
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import Any

from service.errors import StorageError
from service.runtime.schema import version_4, version_5

log = logging.getLogger("millcert.storage")

SCHEMA_VERSION = 5  # SQLite's PRAGMA user_version; PostgreSQL's is Alembic's revision


def fault(exc: BaseException, root: Path | None = None) -> StorageError:
    """The StorageError an OSError or a SQLite error stands for (with `root`, an I/O error on
    a file system without free space is the full disk that it is: SQLite says "disk I/O
    error" when it cannot even make its shared-memory file)."""
    if isinstance(exc, StorageError):
        return exc
    if root is not None:
        try:
            if shutil.disk_usage(root).free < (1 << 20):
                return StorageError("full")
        except OSError:
            pass
    if isinstance(exc, OSError):
        if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            return StorageError("full")
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            return StorageError("read-only")
        return StorageError("io")
    text = str(exc).lower()
    if "full" in text or "no space" in text:
        return StorageError("full")
    if "readonly" in text or "read-only" in text:
        return StorageError("read-only")
    return StorageError("io")


class _Postgres:
    """A psycopg connection behind the sqlite3 calls the store makes (`?` placeholders)."""

    def __init__(self, conn: Any):
        self.conn = conn

    def execute(self, sql: str, params: tuple | list = ()) -> Any:
        return self.conn.execute(sql.replace("?", "%s"), params)


class Database:
    """The connection to a store's database (the SQLite file in the data folder, or the URL's),
    its schema made at the first open."""

    def __init__(self, data_dir: Path, database_url: str | None = None):
        self.root = Path(data_dir)
        self.url = database_url or ""
        self.postgres = self.url.startswith(("postgresql://", "postgres://"))
        if self.url and not self.postgres and not self.url.startswith("sqlite:///"):
            raise ValueError("database_url must be sqlite:///PATH or postgresql://…")
        self.db_path = (
            Path(self.url[len("sqlite:///") :]) if self.url.startswith("sqlite:///") else self.root / "millcert.sqlite3"
        )
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            if self.postgres:
                migrate_postgres(self.url)
            else:
                with self.connect() as db:
                    make_schema(db)
        except (OSError, sqlite3.Error) as exc:
            raise fault(exc, self.root) from exc

    def connect(self) -> AbstractContextManager[Any]:
        """One connection per operation, always closed (a fault leaves no connection behind),
        in autocommit mode; database and OS errors come out as StorageError."""
        return self._pg() if self.postgres else self._sqlite()

    @contextmanager
    def _sqlite(self) -> Iterator[sqlite3.Connection]:
        try:
            db = sqlite3.connect(self.db_path, timeout=30, isolation_level=None)
        except sqlite3.Error as exc:
            raise fault(exc, self.root) from exc
        try:
            # a rollback journal, not WAL: a reader then needs no file of its own, so reads work
            # on a full disk and on a read-only one; writes are few (states, progress)
            if db.execute("PRAGMA journal_mode").fetchone()[0] != "delete":
                db.execute("PRAGMA journal_mode=DELETE")
            db.execute("PRAGMA synchronous=FULL")
            yield db
        except sqlite3.Error as exc:
            raise fault(exc, self.root) from exc
        finally:
            db.close()

    @contextmanager
    def _pg(self) -> Iterator[_Postgres]:
        import psycopg

        try:
            conn = psycopg.connect(self.url, autocommit=True, connect_timeout=10)
        except psycopg.Error as exc:
            raise fault(exc) from exc
        try:
            yield _Postgres(conn)
        except psycopg.Error as exc:
            raise fault(exc) from exc
        finally:
            conn.close()

    @contextmanager
    def locked(self, key: str) -> Iterator[Any]:
        """One connection in a transaction holding the lock of `key` (a tenant's) to its end:
        what it reads and writes under the key is never interleaved with another process's
        (PostgreSQL: an advisory lock of the transaction; SQLite: its write lock, BEGIN IMMEDIATE)."""
        with self.connect() as db:
            if self.postgres:
                db.execute("BEGIN")
                db.execute("SELECT pg_advisory_xact_lock(hashtext(?))", (key,))
            else:
                db.execute("BEGIN IMMEDIATE")
            try:
                yield db
                db.execute("COMMIT")
            except BaseException:
                db.execute("ROLLBACK")
                raise


def make_schema(db: sqlite3.Connection) -> None:
    """The SQLite schema made on a new database, or a version-4 one brought to version 5 (one
    process does it; the others wait, then see it done). A database of another schema is refused."""
    version = db.execute("PRAGMA user_version").fetchone()[0]
    if version == SCHEMA_VERSION:
        return
    if version > SCHEMA_VERSION:
        raise StorageError("io", f"the store's schema is version {version}, newer than this millcert's")
    db.execute("BEGIN IMMEDIATE")
    try:
        version = db.execute("PRAGMA user_version").fetchone()[0]
        if version == 0 and db.execute("SELECT name FROM sqlite_master WHERE name = 'reports'").fetchone():
            version = -1  # a reports table of no version: not made by this store
        if version not in (0, 4, SCHEMA_VERSION):
            raise StorageError(
                "io", f"the store's schema is version {version}, not {SCHEMA_VERSION}: make a new data folder"
            )
        steps = {0: (version_4, version_5), 4: (version_5,), SCHEMA_VERSION: ()}[version]
        for step in steps:
            for statement in step("sqlite"):  # one by one: executescript would commit
                db.execute(statement)
        db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        db.execute("COMMIT")
    except BaseException:
        db.execute("ROLLBACK")
        raise


def migrate_postgres(url: str) -> None:
    """The PostgreSQL schema brought to the newest revision (Alembic, service/runtime/migrations;
    two processes starting at once take turns)."""
    from alembic import command
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(Path(__file__).parent / "migrations"))
    driver = "postgresql+psycopg://" + url.split("://", 1)[1]
    cfg.set_main_option("sqlalchemy.url", driver.replace("%", "%%"))  # configparser's escape
    try:
        command.upgrade(cfg, "head")
    except Exception as exc:  # noqa: BLE001 — a database that cannot be reached or migrated
        log.error("database migration failed: %s", exc)
        raise StorageError("io", "the database cannot be reached or migrated") from None
