"""The schema: SQLAlchemy 2 typed models for sessions, their steps, learner checkpoints and accounts.

Times are stored as UTC. SQLite has no time-zone type, so :class:`UTCDateTime` converts every
value to UTC on the way in and attaches UTC on the way out; PostgreSQL stores ``timestamptz``.
Floats are ``DOUBLE PRECISION`` so that the float32 states and scores come back bit for bit.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    CheckConstraint,
    DateTime,
    Double,
    ForeignKey,
    ForeignKeyConstraint,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    SmallInteger,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from app.domain import (
    N_ACTIONS,
    TLX_MAX,
    TLX_MIN,
    TLX_SCALES,
    Condition,
    CountdownPolicy,
    DecisionKind,
    ObservedBy,
    RobotStatus,
    Role,
    StateSource,
    Status,
    StepInput,
    SupervisorKind,
    sql_in,
)

#: Names for every constraint and index, so that migrations (and SQLite batch operations,
#: which recreate tables) can refer to them.
NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class UTCDateTime(TypeDecorator[datetime]):
    """An aware UTC datetime on every backend; naive values are refused."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError(f"naive datetime {value!r}: storage needs aware (UTC) datetimes")
        value = value.astimezone(UTC)
        # SQLite stores the text without an offset; keep it naive UTC there.
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            return value.replace(tzinfo=UTC)
        return value.astimezone(UTC)


class Base(DeclarativeBase):
    """The declarative base; its metadata carries the naming convention."""

    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class SessionModel(Base):
    """One supervised interaction with one (simulated) child."""

    __tablename__ = "sessions"
    __table_args__ = (
        CheckConstraint(sql_in("status", Status), name="status"),
        CheckConstraint(sql_in("supervisor_kind", SupervisorKind), name="supervisor_kind"),
        CheckConstraint(sql_in("condition", Condition), name="condition"),
        CheckConstraint(sql_in("countdown_policy", CountdownPolicy), name="countdown_policy"),
        CheckConstraint(sql_in("source", StateSource), name="source"),
        CheckConstraint("step_count >= 0", name="step_count"),
        Index("ix_sessions_created_at", "created_at"),
    )

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())
    ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    profile: Mapped[str] = mapped_column(String(40))
    motivation_threshold: Mapped[float] = mapped_column(Double())
    engagement_threshold: Mapped[float] = mapped_column(Double())
    learner: Mapped[str] = mapped_column(String(40))
    learner_config: Mapped[dict[str, Any]] = mapped_column(JSON())
    seed: Mapped[int] = mapped_column(BigInteger())
    countdown_s: Mapped[float | None] = mapped_column(Double())
    condition: Mapped[str] = mapped_column(String(20))
    supervisor_kind: Mapped[str] = mapped_column(String(10))
    pretrained: Mapped[str | None] = mapped_column(String(500))
    status: Mapped[str] = mapped_column(String(10))
    step_count: Mapped[int] = mapped_column(Integer())
    interventions: Mapped[int] = mapped_column(Integer())
    pending_proposal_id: Mapped[str | None] = mapped_column(String(64))
    pending_step: Mapped[int | None] = mapped_column(Integer())
    pending_proposed_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    pending_deadline: Mapped[datetime | None] = mapped_column(UTCDateTime())
    owner: Mapped[str | None] = mapped_column(String(64), index=True)
    """The username of who created the session (``None``: batch runs and sessions from before accounts)."""
    countdown_policy: Mapped[str] = mapped_column(String(10))
    countdown_min_s: Mapped[float] = mapped_column(Double())
    countdown_max_s: Mapped[float] = mapped_column(Double())
    confirm_below: Mapped[float] = mapped_column(Double())
    guard: Mapped[dict[str, Any]] = mapped_column(JSON())
    coach: Mapped[bool] = mapped_column(Boolean(create_constraint=False))
    """Coach mode (``docs/coaching.md``); off for every session stored before it."""
    change_at: Mapped[int | None] = mapped_column(Integer())
    change_to: Mapped[str | None] = mapped_column(String(40))
    deferred_rounds: Mapped[bool] = mapped_column(Boolean(), default=False)
    """Whether the session's learner ran its regular rounds after the next proposal (sessions made
    by older servers, which put them off for speed); a scheduling fact, not a setting: the spec no
    longer carries it, every session now learns each decision whole (false), and nothing reads it."""
    drift: Mapped[float | None] = mapped_column(Double())
    """The simulated child's thresholds drift by this (null: they do not, as before)."""
    drift_steps: Mapped[int] = mapped_column(Integer())
    observation_noise: Mapped[float] = mapped_column(Double())
    """The learner's view of the child is blurred by this noise (0 for every session from before)."""
    source: Mapped[str] = mapped_column(String(10))
    """Where the child's state comes from (``StateSource``; ``simulated`` for every session from before)."""
    settle_s: Mapped[float] = mapped_column(Double())
    robot: Mapped[dict[str, Any] | None] = mapped_column(JSON())
    """Where the action goes (``RobotSettings``); ``None``: the simulated child only (older sessions)."""
    notice: Mapped[dict[str, Any] | None] = mapped_column(JSON())
    """Why a paused session paused, when it was not the supervisor (``{"kind", "step", "message"}``)."""
    observers: Mapped[list[str] | None] = mapped_column(JSON())
    """The usernames the owner gave the session to, to code its child (``None``: nobody else)."""


class StepModel(Base):
    """One executed step of a session: the decision log, the source of truth for resume."""

    __tablename__ = "steps"
    __table_args__ = (
        CheckConstraint(sql_in("decision", DecisionKind), name="decision"),
        CheckConstraint(f"proposed_action BETWEEN 0 AND {N_ACTIONS - 1}", name="proposed_action"),
        CheckConstraint(f"executed_action BETWEEN 0 AND {N_ACTIONS - 1}", name="executed_action"),
        CheckConstraint("step >= 0", name="step"),
        CheckConstraint(f"expert_action BETWEEN 0 AND {N_ACTIONS - 1}", name="expert_action"),
        CheckConstraint(sql_in("input", StepInput), name="input"),
        CheckConstraint(sql_in("state_source", ObservedBy), name="state_source"),
        CheckConstraint(sql_in("robot_status", RobotStatus), name="robot_status"),
    )

    session_id: Mapped[str] = mapped_column(
        String(32), ForeignKey("sessions.id", ondelete="CASCADE"), primary_key=True
    )
    step: Mapped[int] = mapped_column(Integer(), primary_key=True)
    performance: Mapped[float] = mapped_column(Double())
    engagement: Mapped[float] = mapped_column(Double())
    motivation: Mapped[float] = mapped_column(Double())
    proposed_action: Mapped[int] = mapped_column(SmallInteger())
    score_encouragement: Mapped[float] = mapped_column(Double())
    score_waving: Mapped[float] = mapped_column(Double())
    score_proposition: Mapped[float] = mapped_column(Double())
    confidence: Mapped[float] = mapped_column(Double())
    decision: Mapped[str] = mapped_column(String(12))
    supervisor_action: Mapped[int | None] = mapped_column(SmallInteger())
    executed_action: Mapped[int] = mapped_column(SmallInteger())
    intervened: Mapped[bool] = mapped_column(Boolean(create_constraint=False))
    reward: Mapped[float] = mapped_column(Double())
    response_time_ms: Mapped[float | None] = mapped_column(Double())
    proposal_id: Mapped[str | None] = mapped_column(String(64))
    proposed_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    deadline: Mapped[datetime | None] = mapped_column(UTCDateTime())
    decided_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    performance_after: Mapped[float] = mapped_column(Double())
    engagement_after: Mapped[float] = mapped_column(Double())
    motivation_after: Mapped[float] = mapped_column(Double())
    decided_by: Mapped[str | None] = mapped_column(String(64))
    """The username of who decided the step (``None``: a time-out, a batch run, or before accounts)."""
    window_s: Mapped[float | None] = mapped_column(Double())
    requires_confirmation: Mapped[bool] = mapped_column(Boolean(create_constraint=False))
    excluded: Mapped[bool] = mapped_column(Boolean(create_constraint=False))
    exclusion_reason: Mapped[str | None] = mapped_column(String(500))
    excluded_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    excluded_before_step: Mapped[int | None] = mapped_column(Integer())
    expert_action: Mapped[int | None] = mapped_column(SmallInteger())
    """What the expert (the child's own rule) would have done on the state shown, as the sessions
    layer computed it; ``None``: not given (a step stored before coaching), derived on read by
    ``app.sessions.coaching.expert_actions``."""
    input: Mapped[str | None] = mapped_column(String(8))
    """How the decision reached the server (``StepInput``); ``None``: a step stored before it was kept."""
    watched: Mapped[bool | None] = mapped_column(Boolean(create_constraint=False))
    """A page of the session was open and visible at the decision; ``None``: no page involved, or older."""
    state_source: Mapped[str | None] = mapped_column(String(10))
    """Who or what gave the state (``ObservedBy``); ``None``: a step stored before it was kept."""
    state_coder: Mapped[str | None] = mapped_column(String(64))
    robot_status: Mapped[str | None] = mapped_column(String(8))
    """How the robot answered (``RobotStatus``); ``None``: no robot, or no answer yet."""
    robot_done_at: Mapped[datetime | None] = mapped_column(UTCDateTime())


class ObservationModel(Base):
    """One observation of an observed child, as it came (an observer's coding, a sensor's reading).

    Kept as they come, before anything is made of them: a step's state is the latest observation
    at its proposal, its state after the first one after its action (``docs/robots.md``).
    """

    __tablename__ = "observations"
    __table_args__ = (
        CheckConstraint(sql_in("source", ObservedBy), name="source"),
        Index("ix_observations_session_id_at", "session_id", "at"),
    )

    id: Mapped[int] = mapped_column(Integer(), primary_key=True, autoincrement=True)
    session_id: Mapped[str] = mapped_column(String(32), ForeignKey("sessions.id", ondelete="CASCADE"))
    at: Mapped[datetime] = mapped_column(UTCDateTime())
    performance: Mapped[float] = mapped_column(Double())
    engagement: Mapped[float] = mapped_column(Double())
    motivation: Mapped[float] = mapped_column(Double())
    source: Mapped[str] = mapped_column(String(10))
    coder: Mapped[str | None] = mapped_column(String(64))


class CheckpointModel(Base):
    """A cache of a session's env and learner state after ``step`` steps (``torch.save`` bytes).

    Only a cache: the steps are the truth. Resume starts from the latest checkpoint and replays
    the steps after it; a checkpoint at step 0 keeps a pretrained model's weights with the session.
    """

    __tablename__ = "checkpoints"

    session_id: Mapped[str] = mapped_column(
        String(32), ForeignKey("sessions.id", ondelete="CASCADE"), primary_key=True
    )
    step: Mapped[int] = mapped_column(Integer(), primary_key=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())
    payload: Mapped[bytes] = mapped_column(LargeBinary())


# -- accounts (docs/security.md) ------------------------------------------------------------------
# Usernames are never reused (a removed user keeps its row, with ``removed_at``), so a session's
# ``owner`` and a step's ``decided_by`` keep naming the person they named.


class UserModel(Base):
    """A person (or a script's account) with a role; the password is an argon2 hash."""

    __tablename__ = "users"
    __table_args__ = (CheckConstraint(sql_in("role", Role), name="role"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)
    role: Mapped[str] = mapped_column(String(12))
    password_hash: Mapped[str | None] = mapped_column(String(255))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())
    removed_at: Mapped[datetime | None] = mapped_column(UTCDateTime())


class ApiTokenModel(Base):
    """A bearer token: only its SHA-256 is kept (the token itself is shown once)."""

    __tablename__ = "api_tokens"

    id: Mapped[str] = mapped_column(String(16), primary_key=True)
    user_id: Mapped[str] = mapped_column(String(32), ForeignKey("users.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    label: Mapped[str | None] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime())


class WebSessionModel(Base):
    """A signed-in browser: the SHA-256 of its cookie, its CSRF token and when it expires."""

    __tablename__ = "web_sessions"

    id_hash: Mapped[str] = mapped_column(String(64), primary_key=True)
    user_id: Mapped[str] = mapped_column(String(32), ForeignKey("users.id", ondelete="CASCADE"), index=True)
    csrf_token: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime())


class SignInLinkModel(Base):
    """A one-time sign-in link (first run): valid once, until ``expires_at``."""

    __tablename__ = "sign_in_links"

    token_hash: Mapped[str] = mapped_column(String(64), primary_key=True)
    user_id: Mapped[str] = mapped_column(String(32), ForeignKey("users.id", ondelete="CASCADE"), index=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime())
    used_at: Mapped[datetime | None] = mapped_column(UTCDateTime())


# -- studies (docs/studies.md) --------------------------------------------------------------------
# A study's design is kept as the study file's values (JSON): the conditions are session templates,
# read by ``app.studies.design.from_dict``. A participant is an account (trainee, or one made for a
# one-time link, whose SHA-256 is in ``sign_in_links``); their order of conditions is stored as given.


class StudyModel(Base):
    """A study: its name, protocol and design; who created it."""

    __tablename__ = "studies"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    protocol: Mapped[str] = mapped_column(Text())
    design: Mapped[dict[str, Any]] = mapped_column(JSON())
    created_by: Mapped[str | None] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())


class ParticipantModel(Base):
    """A participant of a study: a code (P01…), an account, the order of conditions they were given."""

    __tablename__ = "participants"
    __table_args__ = (
        CheckConstraint("number >= 0", name="number"),
        UniqueConstraint("study_id", "number", name="uq_participants_study_number"),
        UniqueConstraint("study_id", "username", name="uq_participants_study_username"),
    )

    study_id: Mapped[str] = mapped_column(
        String(32), ForeignKey("studies.id", ondelete="CASCADE"), primary_key=True
    )
    code: Mapped[str] = mapped_column(String(8), primary_key=True)
    number: Mapped[int] = mapped_column(Integer())
    """The participant's index from 0 (P01 is 0): the row of the Latin square they took."""
    username: Mapped[str] = mapped_column(String(64), index=True)
    by_link: Mapped[bool] = mapped_column(Boolean(create_constraint=False))
    """Enrolled with a one-time link (an account made for them) rather than an existing account."""
    condition_order: Mapped[list[str]] = mapped_column(JSON())
    enrolled_at: Mapped[datetime] = mapped_column(UTCDateTime())
    withdrawn_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    """When the researcher withdrew the participant (their data is kept, left out of the results)."""


class StudySessionModel(Base):
    """A session run in a study: whose, in which condition, at which position (0: the practice)."""

    __tablename__ = "study_sessions"
    __table_args__ = (
        CheckConstraint("position >= 0", name="position"),
        ForeignKeyConstraint(
            ["study_id", "code"],
            ["participants.study_id", "participants.code"],
            name="fk_study_sessions_participant",
            ondelete="CASCADE",
        ),
        UniqueConstraint("study_id", "code", "position", name="uq_study_sessions_position"),
    )

    session_id: Mapped[str] = mapped_column(
        String(32), ForeignKey("sessions.id", ondelete="CASCADE"), primary_key=True
    )
    study_id: Mapped[str] = mapped_column(String(32), index=True)
    code: Mapped[str] = mapped_column(String(8))
    condition: Mapped[str] = mapped_column(String(200))
    position: Mapped[int] = mapped_column(Integer())
    steps: Mapped[int] = mapped_column(Integer())
    """The session ends itself after this many steps."""


class QuestionnaireModel(Base):
    """The raw NASA-TLX after a study session: six subscales, 0–100 each."""

    __tablename__ = "questionnaires"
    __table_args__ = tuple(
        CheckConstraint(f"{scale} BETWEEN {TLX_MIN} AND {TLX_MAX}", name=scale) for scale in TLX_SCALES
    )

    session_id: Mapped[str] = mapped_column(
        String(32), ForeignKey("study_sessions.session_id", ondelete="CASCADE"), primary_key=True
    )
    mental: Mapped[int] = mapped_column(SmallInteger())
    physical: Mapped[int] = mapped_column(SmallInteger())
    temporal: Mapped[int] = mapped_column(SmallInteger())
    performance: Mapped[int] = mapped_column(SmallInteger())
    effort: Mapped[int] = mapped_column(SmallInteger())
    frustration: Mapped[int] = mapped_column(SmallInteger())
    submitted_at: Mapped[datetime] = mapped_column(UTCDateTime())
    set_at: Mapped[dict[str, str] | None] = mapped_column(JSON())
    """When the participant set each scale (scale → ISO time; null: not known)."""


class SessionLeaseModel(Base):
    """Which server process drives a live session, until when (renewed by it; ``docs/scaling.md``)."""

    __tablename__ = "session_leases"

    session_id: Mapped[str] = mapped_column(
        String(32), ForeignKey("sessions.id", ondelete="CASCADE"), primary_key=True
    )
    owner: Mapped[str] = mapped_column(String(64), index=True)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime())
