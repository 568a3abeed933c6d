"""Alembic's environment for the PostgreSQL store (service.runtime.storage): the revisions are
plain SQL (the store speaks SQL, not an ORM); two processes starting at once take turns on an
advisory lock, so that the schema is migrated once."""

from alembic import context
from sqlalchemy import create_engine, text

LOCK = 0x6D696C6C  # "mill": the advisory lock the migrations are run under

url = context.config.get_main_option("sqlalchemy.url")
if not url:
    raise RuntimeError("the migrations need sqlalchemy.url (service.runtime.database.migrate_postgres sets it)")
engine = create_engine(url, future=True)
with engine.connect() as connection:
    connection.execute(text("SELECT pg_advisory_lock(:k)"), {"k": LOCK})
    try:
        context.configure(connection=connection, target_metadata=None, transactional_ddl=True)
        with context.begin_transaction():
            context.run_migrations()
        connection.commit()
    finally:
        connection.execute(text("SELECT pg_advisory_unlock(:k)"), {"k": LOCK})
        connection.commit()
engine.dispose()
