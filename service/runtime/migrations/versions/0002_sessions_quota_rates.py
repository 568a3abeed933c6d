"""The web page's sessions, each job's reservation of its tenant's quota and the tenants' shared rates: version 5
of service.runtime.schema, the same statements the SQLite store runs.

Revision ID: 0002
Revises: 0001
"""

from alembic import op

from service.runtime.schema import TABLES_5, version_5

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    for statement in version_5("postgresql"):
        op.execute(statement)


def downgrade() -> None:
    for table in TABLES_5:
        op.execute(f"DROP TABLE {table}")
    op.execute("ALTER TABLE reports DROP COLUMN reserved")
