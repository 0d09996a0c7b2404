"""subjects.left_upper_arm_length, left_forearm_hand_length: the left arm's segments (null: the
one pair, upper_arm_length / forearm_hand_length, serves both arms)

Revision ID: 0009_left_segments
Revises: 0008_trial_task
Create Date: 2026-12-23 22:10:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009_left_segments"
down_revision: str | None = "0008_trial_task"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("subjects", schema=None) as batch_op:
        batch_op.add_column(sa.Column("left_upper_arm_length", sa.Float(), nullable=True))
        batch_op.add_column(sa.Column("left_forearm_hand_length", sa.Float(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("subjects", schema=None) as batch_op:
        batch_op.drop_column("left_forearm_hand_length")
        batch_op.drop_column("left_upper_arm_length")
