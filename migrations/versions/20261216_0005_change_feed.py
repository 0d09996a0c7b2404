"""Change notifications: NOTIFY reachlab_changes, '<table>' after each write to the tables the
dashboard polls (backend/cache.py keeps their answers until then).  PostgreSQL only: SQLite has
no NOTIFY, and the API caches nothing there.

Revision ID: 0005_change_feed
Revises: 0004
Create Date: 2026-12-16 19:30:00
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0005_change_feed"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

TABLES = ("subjects", "trials", "jobs")


def upgrade() -> None:
    if op.get_bind().dialect.name != "postgresql":
        return
    # Per statement, not per row: a 480-row insert is one notification, and NOTIFY folds the
    # same payload sent twice in one transaction into one, delivered at its commit.
    op.execute(
        "CREATE OR REPLACE FUNCTION reachlab_notify_change() RETURNS trigger "
        "LANGUAGE plpgsql AS $$ BEGIN PERFORM pg_notify('reachlab_changes', TG_TABLE_NAME); "
        "RETURN NULL; END $$"
    )
    for table in TABLES:
        op.execute(
            f"CREATE TRIGGER reachlab_changes AFTER INSERT OR UPDATE OR DELETE OR TRUNCATE "
            f"ON {table} FOR EACH STATEMENT EXECUTE FUNCTION reachlab_notify_change()"
        )


def downgrade() -> None:
    if op.get_bind().dialect.name != "postgresql":
        return
    for table in TABLES:
        op.execute(f"DROP TRIGGER IF EXISTS reachlab_changes ON {table}")
    op.execute("DROP FUNCTION IF EXISTS reachlab_notify_change()")
