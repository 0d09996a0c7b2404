"""trials.onset_rule: the movement-onset rule a trial was read with (null: the library's default)

Revision ID: 0006_onset_rule
Revises: 0005_change_feed
Create Date: 2026-12-16 19:40:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006_onset_rule"
down_revision: str | None = "0005_change_feed"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.add_column(sa.Column("onset_rule", sa.String(length=20), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.drop_column("onset_rule")
