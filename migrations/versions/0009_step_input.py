"""the step's record: how each decision reached the server, and whether a page watched it

Steps gain ``input`` (``key``, ``pointer``, ``api`` or ``timer``: the countdown ran out) and
``watched`` (a page of the session was open and visible when the step was decided). Both are null
for every step stored before: nobody knows how those were decided.

Frozen: later changes go in new revisions, never here. Types are spelled out.

Revision ID: 0009_step_input
Revises: 0008_harder_children
Create Date: 2026-12-25 03:10:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009_step_input"
down_revision: str | None = "0008_harder_children"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("steps", schema=None) as batch_op:
        batch_op.add_column(sa.Column("input", sa.String(length=8), nullable=True))
        batch_op.add_column(sa.Column("watched", sa.Boolean(create_constraint=False), nullable=True))
        batch_op.create_check_constraint(
            op.f("ck_steps_input"), "input IN ('key', 'pointer', 'api', 'timer')"
        )


def downgrade() -> None:
    with op.batch_alter_table("steps", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("ck_steps_input"), type_="check")
        batch_op.drop_column("watched")
        batch_op.drop_column("input")
