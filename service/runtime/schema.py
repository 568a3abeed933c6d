"""The store's tables, written once for both databases: SQLite (service.runtime.storage
migrates it itself, by `PRAGMA user_version`) and PostgreSQL (the Alembic revisions in
service/runtime/migrations run the same statements).

A version's statements are frozen once released: a later schema is a new function that takes
the previous one forward (ALTER …), called by a new Alembic revision and by the SQLite
migration alike, so that the two databases can never drift apart.
"""

from __future__ import annotations

ACTIVE = ("queued", "running")
TERMINAL = ("done", "failed", "cancelled", "damaged")
DIALECTS = ("sqlite", "postgresql")


def version_4(dialect: str) -> list[str]:
    """Every table and index of schema version 4, for `dialect` (times in REAL, which is a
    double on both; sizes in a 64-bit integer: INTEGER on SQLite, BIGINT on PostgreSQL). Each
    statement may be run again (IF NOT EXISTS)."""
    if dialect not in DIALECTS:
        raise ValueError(f"unknown dialect {dialect!r}: one of {', '.join(DIALECTS)}")
    time = "REAL" if dialect == "sqlite" else "DOUBLE PRECISION"
    big = "INTEGER" if dialect == "sqlite" else "BIGINT"
    states = ", ".join(f"'{s}'" for s in ACTIVE + TERMINAL)
    return [
        f"""CREATE TABLE IF NOT EXISTS reports (
    id TEXT PRIMARY KEY,
    tenant TEXT NOT NULL DEFAULT '',
    created {time} NOT NULL,
    updated {time} NOT NULL,
    status TEXT NOT NULL CHECK (status IN ({states})),
    progress {time} NOT NULL DEFAULT 0,
    stage TEXT NOT NULL DEFAULT '',
    filename TEXT NOT NULL DEFAULT '',
    request TEXT NOT NULL,
    verdict TEXT,
    summary TEXT,
    error TEXT,
    files TEXT NOT NULL DEFAULT '{{}}',
    bytes {big} NOT NULL DEFAULT 0,
    owner TEXT NOT NULL DEFAULT ''
)""",
        "CREATE INDEX IF NOT EXISTS reports_created ON reports (created)",
        "CREATE INDEX IF NOT EXISTS reports_updated ON reports (updated)",
        "CREATE INDEX IF NOT EXISTS reports_tenant ON reports (tenant, created)",
        "CREATE INDEX IF NOT EXISTS reports_status ON reports (status, owner)",
        f"""CREATE TABLE IF NOT EXISTS tokens (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    tenant TEXT NOT NULL,
    scopes TEXT NOT NULL,
    hash TEXT NOT NULL UNIQUE,
    created {time} NOT NULL,
    revoked {time}
)""",
        "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
        f"""CREATE TABLE IF NOT EXISTS batches (
    id TEXT PRIMARY KEY,
    tenant TEXT NOT NULL DEFAULT '',
    created {time} NOT NULL,
    name TEXT NOT NULL DEFAULT '',
    request TEXT NOT NULL,
    items TEXT NOT NULL
)""",
        "CREATE INDEX IF NOT EXISTS batches_tenant ON batches (tenant, created)",
        f"""CREATE TABLE IF NOT EXISTS dispatchers (
    id TEXT PRIMARY KEY,
    seen {time} NOT NULL,
    host TEXT NOT NULL DEFAULT '',
    pid {big} NOT NULL DEFAULT 0,
    started TEXT NOT NULL DEFAULT ''
)""",
    ]


def version_5(dialect: str) -> list[str]:
    """What version 5 adds to version 4: the web page's sessions (a cookie's secret, stored
    hashed, made from a token, with its CSRF token and its end), each job's bytes reserved of its
    tenant's quota for the files it has still to write (reports.reserved), and the tenants' rates
    (a token bucket each: shared by every API process of the store)."""
    if dialect not in DIALECTS:
        raise ValueError(f"unknown dialect {dialect!r}: one of {', '.join(DIALECTS)}")
    time = "REAL" if dialect == "sqlite" else "DOUBLE PRECISION"
    big = "INTEGER" if dialect == "sqlite" else "BIGINT"
    return [
        f"""CREATE TABLE IF NOT EXISTS sessions (
    id TEXT PRIMARY KEY,
    token TEXT NOT NULL,
    csrf TEXT NOT NULL,
    created {time} NOT NULL,
    expires {time} NOT NULL
)""",
        "CREATE INDEX IF NOT EXISTS sessions_token ON sessions (token)",
        f"ALTER TABLE reports ADD COLUMN reserved {big} NOT NULL DEFAULT 0",
        f"""CREATE TABLE IF NOT EXISTS rates (
    tenant TEXT PRIMARY KEY,
    level {time} NOT NULL,
    at {time} NOT NULL
)""",
    ]


# the tables in the reverse of their creation (versions 4 and 5), as a downgrade drops them
TABLES_5 = ("rates", "sessions")  # and reports.reserved
TABLES = ("dispatchers", "batches", "meta", "tokens", "reports")
