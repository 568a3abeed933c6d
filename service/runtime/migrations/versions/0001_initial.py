"""The store's schema on PostgreSQL: reports, tokens, batches, dispatchers, meta — version 4
of service.runtime.schema, the same statements the SQLite store runs.

Revision ID: 0001
Revises:
"""

from alembic import op

from service.runtime.schema import TABLES, version_4

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    for statement in version_4("postgresql"):
        op.execute(statement)


def downgrade() -> None:
    for table in TABLES:
        op.execute(f"DROP TABLE {table}")
