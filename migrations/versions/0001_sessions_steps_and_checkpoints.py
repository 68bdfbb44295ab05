"""sessions, steps and checkpoints: the first schema

Frozen: later changes go in new revisions, never here. Types are spelled out (no imports from
app.store.models) so that the migration keeps meaning what it meant when the models move on.

Revision ID: 0001
Revises:
Create Date: 2026-12-13 06:08:39.530446
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = '0001'
down_revision: str | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table('sessions',
    sa.Column('id', sa.String(length=32), nullable=False),
    sa.Column('name', sa.String(length=200), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('ended_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('profile', sa.String(length=40), nullable=False),
    sa.Column('motivation_threshold', sa.Double(), nullable=False),
    sa.Column('engagement_threshold', sa.Double(), nullable=False),
    sa.Column('learner', sa.String(length=40), nullable=False),
    sa.Column('learner_config', sa.JSON(), nullable=False),
    sa.Column('seed', sa.BigInteger(), nullable=False),
    sa.Column('countdown_s', sa.Double(), nullable=True),
    sa.Column('condition', sa.String(length=20), nullable=False),
    sa.Column('supervisor_kind', sa.String(length=10), nullable=False),
    sa.Column('pretrained', sa.String(length=500), nullable=True),
    sa.Column('status', sa.String(length=10), nullable=False),
    sa.Column('step_count', sa.Integer(), nullable=False),
    sa.Column('interventions', sa.Integer(), nullable=False),
    sa.Column('pending_proposal_id', sa.String(length=64), nullable=True),
    sa.Column('pending_step', sa.Integer(), nullable=True),
    sa.Column('pending_proposed_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('pending_deadline', sa.DateTime(timezone=True), nullable=True),
    sa.CheckConstraint("condition IN ('supervised', 'unsupervised', 'autonomous')", name=op.f('ck_sessions_condition')),
    sa.CheckConstraint("status IN ('running', 'paused', 'ended')", name=op.f('ck_sessions_status')),
    sa.CheckConstraint("supervisor_kind IN ('person', 'script', 'api')", name=op.f('ck_sessions_supervisor_kind')),
    sa.CheckConstraint('step_count >= 0', name=op.f('ck_sessions_step_count')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_sessions'))
    )
    with op.batch_alter_table('sessions', schema=None) as batch_op:
        batch_op.create_index('ix_sessions_created_at', ['created_at'], unique=False)

    op.create_table('checkpoints',
    sa.Column('session_id', sa.String(length=32), nullable=False),
    sa.Column('step', sa.Integer(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('payload', sa.LargeBinary(), nullable=False),
    sa.ForeignKeyConstraint(['session_id'], ['sessions.id'], name=op.f('fk_checkpoints_session_id_sessions'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('session_id', 'step', name=op.f('pk_checkpoints'))
    )
    op.create_table('steps',
    sa.Column('session_id', sa.String(length=32), nullable=False),
    sa.Column('step', sa.Integer(), nullable=False),
    sa.Column('performance', sa.Double(), nullable=False),
    sa.Column('engagement', sa.Double(), nullable=False),
    sa.Column('motivation', sa.Double(), nullable=False),
    sa.Column('proposed_action', sa.SmallInteger(), nullable=False),
    sa.Column('score_encouragement', sa.Double(), nullable=False),
    sa.Column('score_waving', sa.Double(), nullable=False),
    sa.Column('score_proposition', sa.Double(), nullable=False),
    sa.Column('confidence', sa.Double(), nullable=False),
    sa.Column('decision', sa.String(length=12), nullable=False),
    sa.Column('supervisor_action', sa.SmallInteger(), nullable=True),
    sa.Column('executed_action', sa.SmallInteger(), nullable=False),
    sa.Column('intervened', sa.Boolean(), nullable=False),
    sa.Column('reward', sa.Double(), nullable=False),
    sa.Column('response_time_ms', sa.Double(), nullable=True),
    sa.Column('proposal_id', sa.String(length=64), nullable=True),
    sa.Column('proposed_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('deadline', sa.DateTime(timezone=True), nullable=True),
    sa.Column('decided_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('performance_after', sa.Double(), nullable=False),
    sa.Column('engagement_after', sa.Double(), nullable=False),
    sa.Column('motivation_after', sa.Double(), nullable=False),
    sa.CheckConstraint("decision IN ('accepted', 'overridden', 'timed_out', 'autonomous')", name=op.f('ck_steps_decision')),
    sa.CheckConstraint('executed_action BETWEEN 0 AND 2', name=op.f('ck_steps_executed_action')),
    sa.CheckConstraint('proposed_action BETWEEN 0 AND 2', name=op.f('ck_steps_proposed_action')),
    sa.CheckConstraint('step >= 0', name=op.f('ck_steps_step')),
    sa.ForeignKeyConstraint(['session_id'], ['sessions.id'], name=op.f('fk_steps_session_id_sessions'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('session_id', 'step', name=op.f('pk_steps'))
    )


def downgrade() -> None:
    op.drop_table('steps')
    op.drop_table('checkpoints')
    with op.batch_alter_table('sessions', schema=None) as batch_op:
        batch_op.drop_index('ix_sessions_created_at')

    op.drop_table('sessions')
