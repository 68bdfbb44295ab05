"""harder children: thresholds that drift over the session, and a view of the child through noise

Sessions gain ``drift`` (the simulated child's thresholds drift by this over ``drift_steps``
steps; null for every session stored before: their children do not drift), ``drift_steps``
(1000 for those) and ``observation_noise`` (the standard deviation of the noise on what the
learner sees; 0 for those: it saw the state).

Frozen: later changes go in new revisions, never here. Types are spelled out.

Revision ID: 0008_harder_children
Revises: 0007_leases
Create Date: 2026-12-24 23:30:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008_harder_children"
down_revision: str | None = "0007_leases"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("drift", sa.Double(), nullable=True))
        batch_op.add_column(sa.Column("drift_steps", sa.Integer(), nullable=False, server_default="1000"))
        batch_op.add_column(sa.Column("observation_noise", sa.Double(), nullable=False, server_default="0"))
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.alter_column("drift_steps", server_default=None)
        batch_op.alter_column("observation_noise", server_default=None)


def downgrade() -> None:
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.drop_column("observation_noise")
        batch_op.drop_column("drift_steps")
        batch_op.drop_column("drift")
