"""The store's schema: made whole on a new database (SQLite by itself, PostgreSQL by Alembic),
the same tables in both; a database of another schema is refused with its version, and
nothing in it is changed."""

import sqlite3

import pytest

from service.errors import StorageError
from service.runtime.database import SCHEMA_VERSION
from service.runtime.schema import version_4
from service.runtime.storage import Store


def test_a_new_store_has_every_table_and_keeps_reports_and_batches(tmp_path):
    store = Store(tmp_path)
    with sqlite3.connect(store.db_path) as db:
        assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        indexes = {r[1] for r in db.execute("PRAGMA index_list(reports)")}
    assert {"reports", "batches", "dispatchers", "meta"} <= tables
    assert {"reports_status", "reports_created", "reports_tenant"} <= indexes
    rid = "ab" * 16
    with sqlite3.connect(store.db_path) as db:
        db.execute(
            "INSERT INTO reports (id, tenant, created, updated, status, request, files, bytes) "
            "VALUES (?, 'acme', 1, 1, 'done', '{}', '{\"report.json\": \"x\"}', 123)",
            (rid,),
        )
    store = Store(tmp_path)  # opened again: nothing to make, nothing lost
    rec = store.get(rid)
    assert rec is not None and (rec.tenant, rec.files, rec.bytes) == ("acme", {"report.json": "x"}, 123)
    bid = store.create_batch("b", {"parameters": {}}, [{"name": "a.nc", "report": rid}], "acme")
    assert store.get_batch(bid, "acme")["items"] == [{"name": "a.nc", "report": rid}]
    assert store.get_batch(bid, "other") is None


def test_a_version_4_store_is_brought_to_version_5_keeping_its_reports(tmp_path):
    """Version 5 adds sign-in sessions, the shared rate buckets and a report's reserved bytes:
    a store of version 4 (the previous release) is upgraded in place, nothing of it lost."""
    db_path = tmp_path / "millcert.sqlite3"
    with sqlite3.connect(db_path) as db:
        for statement in version_4("sqlite"):
            db.execute(statement)
        db.execute(
            "INSERT INTO reports (id, tenant, created, updated, status, request, files, bytes) "
            "VALUES ('" + "ab" * 16 + "', 'acme', 1, 1, 'done', '{}', '{}', 123)"
        )
        db.execute("PRAGMA user_version = 4")
    store = Store(tmp_path)
    rec = store.get("ab" * 16)
    assert rec is not None and (rec.tenant, rec.bytes) == ("acme", 123)
    assert store.usage("acme") == (123, 0)
    with sqlite3.connect(db_path) as db:
        assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 5
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        assert db.execute("SELECT reserved FROM reports WHERE tenant = 'acme'").fetchone() == (0,)
    assert {"sessions", "rates"} <= tables
    assert store.take_rate("acme", 2) == 0.0 and store.take_rate("acme", 2) == 0.0 and store.take_rate("acme", 2) > 0


@pytest.mark.parametrize("version", [1, 3, SCHEMA_VERSION + 1])
def test_a_database_of_another_schema_is_refused_with_its_version_and_left_as_it_is(tmp_path, version):
    db_path = tmp_path / "millcert.sqlite3"
    with sqlite3.connect(db_path) as db:
        db.execute("CREATE TABLE reports (id TEXT PRIMARY KEY, created REAL, status TEXT)")
        db.execute("INSERT INTO reports VALUES ('r', 1, 'done')")
        db.execute(f"PRAGMA user_version = {version}")
    with pytest.raises(StorageError, match=f"version {version}"):
        Store(tmp_path)
    with sqlite3.connect(db_path) as db:
        assert db.execute("PRAGMA user_version").fetchone()[0] == version
        assert db.execute("SELECT * FROM reports").fetchall() == [("r", 1.0, "done")]


def test_a_reports_table_of_no_version_is_refused(tmp_path):
    with sqlite3.connect(tmp_path / "millcert.sqlite3") as db:
        db.execute("CREATE TABLE reports (id TEXT PRIMARY KEY)")
    with pytest.raises(StorageError, match="version -1"):
        Store(tmp_path)


def test_sqlite_and_postgresql_hold_the_same_tables_columns_and_indexes(tmp_path, postgres):
    """One schema (service.runtime.schema) for both: what each database says it holds agrees,
    table by table, column by column (name, nullability), index by index."""
    import psycopg

    from tests.helpers.postgres import postgres_url

    store = Store(tmp_path)
    with sqlite3.connect(store.db_path) as db:
        tables = [r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        lite = {t: {(r[1], bool(r[3] or r[5])) for r in db.execute(f"PRAGMA table_info({t})")} for t in tables}
        lite_ix = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'index' AND sql IS NOT NULL")}
    with postgres_url(postgres) as url:
        Store(tmp_path / "pg", url)
        with psycopg.connect(url) as c:
            schema = c.execute("SELECT current_schema()").fetchone()[0]
            rows = c.execute(
                "SELECT table_name, column_name, is_nullable = 'NO' FROM information_schema.columns "
                "WHERE table_schema = %s AND table_name <> 'alembic_version'",
                (schema,),
            ).fetchall()
            pg_ix = {
                r[0]
                for r in c.execute(
                    "SELECT indexname FROM pg_indexes WHERE schemaname = %s AND indexname NOT LIKE '%%_pkey' "
                    "AND indexname NOT LIKE '%%_key' AND tablename <> 'alembic_version'",
                    (schema,),
                )
            }
    pg: dict[str, set] = {}
    for table, column, required in rows:
        pg.setdefault(table, set()).add((column, required))
    assert lite == pg
    assert lite_ix == pg_ix
    assert {"reports", "tokens", "meta", "batches", "dispatchers", "sessions", "rates"} == set(pg)
