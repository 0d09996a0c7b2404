"""trials.task: the reaching task a trial was recorded in (bar, point; null: not said)

Revision ID: 0008_trial_task
Revises: 0007_job_outbox
Create Date: 2026-12-23 21:40:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008_trial_task"
down_revision: str | None = "0007_job_outbox"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.add_column(sa.Column("task", sa.String(length=10), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.drop_column("task")
