"""jobs.unsent: the outbox of jobs whose tasks have not reached the broker yet

Revision ID: 0007_job_outbox
Revises: 0006_onset_rule
Create Date: 2026-12-23 21:45:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007_job_outbox"
down_revision: str | None = "0006_onset_rule"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("unsent", sa.Boolean(), nullable=False, server_default=sa.false())
        )


def downgrade() -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_column("unsent")
