"""subjects.attributes: free-form subject metadata (JSON object)

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-14 12:00:00
"""

import json
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# How backend/demo.py wrote a synthetic subject's generating mix before this revision.
LEGACY_NOTES = "synthetic (reachlab synth); generating mix "


def upgrade() -> None:
    # The server default gives the rows already there an empty object.
    with op.batch_alter_table("subjects", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("attributes", sa.JSON(), server_default=sa.text("'{}'"), nullable=False)
        )
    # Demo subjects made before: their mix moves to attributes (the notes stay as they were, so
    # a downgrade loses nothing), else the demo would not know them and load its study again.
    subjects = sa.table(
        "subjects",
        sa.column("id", sa.Integer),
        sa.column("notes", sa.Text),
        sa.column("attributes", sa.JSON),
    )
    conn = op.get_bind()
    rows = conn.execute(
        sa.select(subjects.c.id, subjects.c.notes).where(
            subjects.c.notes.startswith(LEGACY_NOTES, autoescape=True)
        )
    ).all()
    for subject_id, notes in rows:
        try:
            mix = json.loads(notes[len(LEGACY_NOTES) :])
        except ValueError:
            continue
        conn.execute(
            subjects.update()
            .where(subjects.c.id == subject_id)
            .values(attributes={"source": "reachlab synth", "generating_mix": mix})
        )


def downgrade() -> None:
    with op.batch_alter_table("subjects", schema=None) as batch_op:
        batch_op.drop_column("attributes")
