"""real sessions: where the child's state comes from, where the action goes, and what came back

Sessions gain ``source`` (``simulated`` for every session stored before), ``settle_s``,
``robot`` (null: the simulated child only), ``observers`` (who may code the child; null: nobody
but the owner) and ``notice`` (why a paused session paused when the supervisor did not pause it). Users may have the new role ``observer``. Steps gain ``state_source`` and ``state_coder`` (who
or what gave the state), ``robot_status`` and ``robot_done_at`` (the robot's answer); null for
every step stored before. A new table keeps every observation of an observed child as it came.

Frozen: later changes go in new revisions, never here. Types are spelled out.

Revision ID: 0011_observed_sessions
Revises: 0010_study_pages
Create Date: 2026-12-25 07:00:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011_observed_sessions"
down_revision: str | None = "0010_study_pages"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("source", sa.String(length=10), nullable=False, server_default="simulated")
        )
        batch_op.add_column(sa.Column("settle_s", sa.Double(), nullable=False, server_default="3.0"))
        batch_op.add_column(sa.Column("robot", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("observers", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("notice", sa.JSON(), nullable=True))
        batch_op.create_check_constraint(op.f("ck_sessions_source"), "source IN ('simulated', 'observed')")
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.alter_column("source", server_default=None)
        batch_op.alter_column("settle_s", server_default=None)
    with op.batch_alter_table("steps", schema=None) as batch_op:
        batch_op.add_column(sa.Column("state_source", sa.String(length=10), nullable=True))
        batch_op.add_column(sa.Column("state_coder", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("robot_status", sa.String(length=8), nullable=True))
        batch_op.add_column(sa.Column("robot_done_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.create_check_constraint(
            op.f("ck_steps_state_source"), "state_source IN ('simulated', 'observer', 'api', 'mqtt')"
        )
        batch_op.create_check_constraint(
            op.f("ck_steps_robot_status"), "robot_status IN ('done', 'failed', 'timeout', 'stopped')"
        )
    op.create_table(
        "observations",
        sa.Column("id", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("session_id", sa.String(length=32), nullable=False),
        sa.Column("at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("performance", sa.Double(), nullable=False),
        sa.Column("engagement", sa.Double(), nullable=False),
        sa.Column("motivation", sa.Double(), nullable=False),
        sa.Column("source", sa.String(length=10), nullable=False),
        sa.Column("coder", sa.String(length=64), nullable=True),
        sa.CheckConstraint(
            "source IN ('simulated', 'observer', 'api', 'mqtt')", name=op.f("ck_observations_source")
        ),
        sa.ForeignKeyConstraint(
            ["session_id"],
            ["sessions.id"],
            name=op.f("fk_observations_session_id_sessions"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_observations")),
    )
    op.create_index("ix_observations_session_id_at", "observations", ["session_id", "at"], unique=False)
    with op.batch_alter_table("users", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("ck_users_role"), type_="check")
        batch_op.create_check_constraint(
            op.f("ck_users_role"), "role IN ('observer', 'trainee', 'researcher', 'admin')"
        )


def downgrade() -> None:
    with op.batch_alter_table("users", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("ck_users_role"), type_="check")
        batch_op.create_check_constraint(op.f("ck_users_role"), "role IN ('trainee', 'researcher', 'admin')")
    op.drop_index("ix_observations_session_id_at", table_name="observations")
    op.drop_table("observations")
    with op.batch_alter_table("steps", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("ck_steps_robot_status"), type_="check")
        batch_op.drop_constraint(op.f("ck_steps_state_source"), type_="check")
        batch_op.drop_column("robot_done_at")
        batch_op.drop_column("robot_status")
        batch_op.drop_column("state_coder")
        batch_op.drop_column("state_source")
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("ck_sessions_source"), type_="check")
        batch_op.drop_column("notice")
        batch_op.drop_column("observers")
        batch_op.drop_column("robot")
        batch_op.drop_column("settle_s")
        batch_op.drop_column("source")
