"""The store's schema migrations: a database of an earlier version opens with its reports whole."""

import sqlite3

from service.runtime.storage import SCHEMA_VERSION, Store


def _row(db_path, rid):
    with sqlite3.connect(db_path) as db:
        return db.execute("SELECT id, tenant, files, bytes FROM reports WHERE id = ?", (rid,)).fetchone()


def test_a_version_2_database_gains_batches_and_keeps_its_reports(tmp_path):
    store = Store(tmp_path)
    rid = "ab" * 16
    with sqlite3.connect(store.db_path) as db:
        db.execute(
            "INSERT INTO reports (id, tenant, created, updated, status, request, files, bytes) "
            "VALUES (?, 'acme', 1, 1, 'done', '{}', '{\"report.json\": \"x\"}', 123)",
            (rid,),
        )
        db.execute("DROP TABLE batches")
        db.execute("PRAGMA user_version = 2")
    store = Store(tmp_path)  # migrates
    assert _row(store.db_path, rid) == (rid, "acme", '{"report.json": "x"}', 123)
    with sqlite3.connect(store.db_path) as db:
        assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    bid = store.create_batch("b", {"parameters": {}}, [{"name": "a.nc", "report": rid}], "acme")
    assert store.get_batch(bid, "acme")["items"] == [{"name": "a.nc", "report": rid}]
    assert store.get_batch(bid, "other") is None


def test_a_version_1_database_is_rebuilt_with_its_rows(tmp_path):
    db_path = tmp_path / "millcert.sqlite3"
    with sqlite3.connect(db_path) as db:
        db.execute(
            "CREATE TABLE reports (id TEXT PRIMARY KEY, created REAL, updated REAL, status TEXT, progress REAL, "
            "stage TEXT, filename TEXT, request TEXT, verdict TEXT, summary TEXT, error TEXT)"
        )
        db.execute(
            "INSERT INTO reports VALUES ('" + "cd" * 16 + "', 1, 2, 'done', 1, 'done', 'a.nc', '{}', "
            "'certified', NULL, NULL)"
        )
    store = Store(tmp_path)
    rec = store.get("cd" * 16)
    assert rec is not None and rec.status == "done" and rec.verdict == "certified" and rec.tenant == ""


def test_a_version_3_database_gains_owners_and_their_index(tmp_path):
    store = Store(tmp_path)
    with sqlite3.connect(store.db_path) as db:
        db.execute("INSERT INTO reports (id, created, updated, status, request) VALUES ('r3', 1, 1, 'queued', '{}')")
        db.execute("DROP INDEX reports_status")
        db.execute("ALTER TABLE reports DROP COLUMN owner")
        db.execute("PRAGMA user_version = 3")
    store = Store(tmp_path)
    with sqlite3.connect(store.db_path) as db:
        assert db.execute("SELECT id, owner FROM reports").fetchall() == [("r3", "")]
        indexes = {r[1] for r in db.execute("PRAGMA index_list(reports)")}
    assert {"reports_status", "reports_created", "reports_tenant"} <= indexes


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
    assert {"reports", "tokens", "meta", "batches", "dispatchers"} == set(pg)
