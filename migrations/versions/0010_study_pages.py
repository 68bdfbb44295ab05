"""study pages: a participant withdrawn, and when each NASA-TLX scale was set

Participants gain ``withdrawn_at`` (when the researcher withdrew them; null for every participant
stored before: none was). Questionnaires gain ``set_at`` (when the participant set each of the six
scales, as JSON: scale → ISO time; null for the answers stored before, whose times are unknown).

Only new columns on the two study tables, so the revision can follow any revision that leaves
them as ``0005_studies`` made them.

Frozen: later changes go in new revisions, never here. Types are spelled out.

Revision ID: 0010_study_pages
Revises: 0009_step_input
Create Date: 2026-12-25 03:20:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0010_study_pages"
down_revision: str | None = "0009_step_input"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("participants", schema=None) as batch_op:
        batch_op.add_column(sa.Column("withdrawn_at", sa.DateTime(timezone=True), nullable=True))
    with op.batch_alter_table("questionnaires", schema=None) as batch_op:
        batch_op.add_column(sa.Column("set_at", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("questionnaires", schema=None) as batch_op:
        batch_op.drop_column("set_at")
    with op.batch_alter_table("participants", schema=None) as batch_op:
        batch_op.drop_column("withdrawn_at")
