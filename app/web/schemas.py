"""The JSON API's bodies (the contract scripted supervisors rely on) and their converters."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from app.config import COUNTDOWN_MAX_S, COUNTDOWN_MIN_S
from app.live.manager import Snapshot
from app.live.views import DecisionView, ProposalView, StepView
from app.store import SessionInfo

ActionName = Literal["encouragement", "waving", "proposition"]
ProfileName = Literal["high", "asymmetric", "low"]
LearnerName = Literal["sparc", "paper", "random"]
Threshold = Annotated[float, Field(ge=0.0, le=1.0)]


def iso(t: float | datetime | None) -> datetime | None:
    """An aware UTC datetime from epoch seconds or a datetime."""
    if t is None:
        return None
    if isinstance(t, datetime):
        return t if t.tzinfo else t.replace(tzinfo=UTC)
    return datetime.fromtimestamp(t, UTC)


# -- requests ---------------------------------------------------------------------------------


class ChildThresholds(BaseModel):
    """A custom child: the thresholds a proposition needs to be a good classification."""

    model_config = ConfigDict(extra="forbid")

    motivation_threshold: Threshold
    engagement_threshold: Threshold


class SessionCreate(BaseModel):
    """``POST /api/sessions``: omitted fields take their defaults (``countdown_s``: the server's)."""

    model_config = ConfigDict(extra="forbid")

    name: Annotated[str, Field(min_length=1, max_length=200)] | None = None
    child: ProfileName | ChildThresholds = "high"
    learner: LearnerName = "sparc"
    seed: Annotated[int, Field(ge=0, lt=2**63)] | None = None
    countdown_s: float | None = None
    supervisor_kind: Literal["person", "script", "api"] = "api"
    pretrained: Annotated[str, Field(min_length=1, max_length=500)] | None = None

    @field_validator("countdown_s")
    @classmethod
    def _countdown(cls, value: float | None) -> float | None:
        if value is not None and not COUNTDOWN_MIN_S <= value <= COUNTDOWN_MAX_S:
            raise ValueError(f"countdown_s must be in [{COUNTDOWN_MIN_S}, {COUNTDOWN_MAX_S}] seconds or null")
        return value


class DecisionIn(BaseModel):
    """``POST /api/sessions/{id}/decisions``: ``action`` null or the proposed one accepts."""

    model_config = ConfigDict(extra="forbid")

    proposal_id: Annotated[str, Field(min_length=1, max_length=200)]
    action: ActionName | None = None
    response_time_ms: Annotated[float, Field(ge=0, le=3_600_000)] | None = None


# -- responses --------------------------------------------------------------------------------


class StateOut(BaseModel):
    performance: float
    engagement: float
    motivation: float


class ChildOut(BaseModel):
    profile: str
    motivation_threshold: float
    engagement_threshold: float


class SessionOut(BaseModel):
    """A session: its settings, status and counters."""

    id: str
    name: str
    status: Literal["running", "paused", "ended"]
    step: int = Field(description="steps executed")
    child: ChildOut
    learner: str
    seed: int
    countdown_s: float | None
    interventions: int
    intervention_rate: float
    created_at: datetime
    ended_at: datetime | None
    condition: str
    supervisor_kind: str
    pretrained: str | None
    pending_proposal_id: str | None


class ProposalOut(BaseModel):
    """The pending proposal; ``deadline`` is absolute (null: no countdown, wait for a decision)."""

    proposal_id: str
    step: int
    state: StateOut
    action: ActionName
    scores: dict[str, float]
    confidence: float
    deadline: datetime | None
    proposed_at: datetime
    countdown_s: float | None


class StepOut(BaseModel):
    """One executed step, with the cumulative counts the charts draw."""

    step: int
    proposal_id: str
    state: StateOut
    proposed_action: ActionName
    scores: dict[str, float]
    confidence: float
    decision: Literal["accepted", "overridden", "timed_out", "autonomous"]
    executed_action: ActionName
    intervened: bool
    state_after: StateOut
    decided_at: datetime | None
    response_time_ms: float | None
    interventions: int
    proposed_counts: dict[str, int]


class DecisionOut(BaseModel):
    """The outcome of a decision and the next proposal."""

    step: int
    proposal_id: str
    proposed_action: ActionName
    executed_action: ActionName
    decision: Literal["accepted", "overridden", "timed_out", "autonomous"]
    intervened: bool
    state: StateOut
    state_after: StateOut
    scores: dict[str, float]
    confidence: float
    response_time_ms: float | None
    decided_at: datetime | None
    interventions: int
    """Cumulative interventions of the session after this step."""
    proposed_counts: dict[str, int]
    """Cumulative proposals per action after this step."""
    next_proposal: ProposalOut | None


class SnapshotOut(BaseModel):
    """The first event of every stream: everything needed to draw the session from scratch."""

    seq: int
    server_time: datetime
    session: SessionOut
    proposal: ProposalOut | None
    history: list[StepOut]


class StepEventOut(BaseModel):
    """A ``step`` event: the executed step and the session after it."""

    seq: int
    step: StepOut
    session: SessionOut


class ProposalEventOut(BaseModel):
    """A ``proposal`` event: the new pending proposal."""

    seq: int
    proposal: ProposalOut


class StatusEventOut(BaseModel):
    """A ``status`` event: the session after a pause, resume or end."""

    seq: int
    session: SessionOut


class ErrorOut(BaseModel):
    detail: Any


# -- converters -------------------------------------------------------------------------------


def session_out(info: SessionInfo) -> SessionOut:
    """The API's view of a stored session."""
    spec = info.spec
    return SessionOut(
        id=str(info.id),
        name=spec.name,
        status=info.status,
        step=info.step_count,
        child=ChildOut(
            profile=spec.profile,
            motivation_threshold=float(spec.motivation_threshold or 0.0),
            engagement_threshold=float(spec.engagement_threshold or 0.0),
        ),
        learner=spec.learner,
        seed=spec.seed,
        countdown_s=spec.countdown_s,
        interventions=info.interventions,
        intervention_rate=info.interventions / info.step_count if info.step_count else 0.0,
        created_at=iso(info.created_at) or datetime.now(UTC),
        ended_at=iso(info.ended_at),
        condition=spec.condition,
        supervisor_kind=spec.supervisor_kind,
        pretrained=spec.pretrained,
        pending_proposal_id=info.pending_proposal_id,
    )


def proposal_out(p: ProposalView) -> ProposalOut:
    """The API's view of a pending proposal."""
    return ProposalOut(
        proposal_id=p.proposal_id,
        step=p.step,
        state=StateOut(**p.state),
        action=p.action,  # type: ignore[arg-type]
        scores=p.scores,
        confidence=p.confidence,
        deadline=iso(p.deadline),
        proposed_at=iso(p.proposed_at) or datetime.now(UTC),
        countdown_s=p.countdown_s,
    )


def step_out(s: StepView) -> StepOut:
    """The API's view of an executed step."""
    return StepOut(
        step=s.step,
        proposal_id=s.proposal_id,
        state=StateOut(**s.state),
        proposed_action=s.proposed_action,  # type: ignore[arg-type]
        scores=s.scores,
        confidence=s.confidence,
        decision=s.decision,  # type: ignore[arg-type]
        executed_action=s.executed_action,  # type: ignore[arg-type]
        intervened=s.intervened,
        state_after=StateOut(**s.state_after),
        decided_at=iso(s.decided_at),
        response_time_ms=s.response_time_ms,
        interventions=s.interventions,
        proposed_counts=s.proposed_counts,
    )


def decision_out(d: DecisionView) -> DecisionOut:
    """The API's view of a decision's outcome."""
    s = d.step
    return DecisionOut(
        step=s.step,
        proposal_id=s.proposal_id,
        proposed_action=s.proposed_action,  # type: ignore[arg-type]
        executed_action=s.executed_action,  # type: ignore[arg-type]
        decision=s.decision,  # type: ignore[arg-type]
        intervened=s.intervened,
        state=StateOut(**s.state),
        state_after=StateOut(**s.state_after),
        scores=s.scores,
        confidence=s.confidence,
        response_time_ms=s.response_time_ms,
        decided_at=iso(s.decided_at),
        interventions=s.interventions,
        proposed_counts=s.proposed_counts,
        next_proposal=proposal_out(d.next_proposal) if d.next_proposal else None,
    )


def snapshot_out(snap: Snapshot) -> SnapshotOut:
    """The API's view of a session snapshot."""
    return SnapshotOut(
        seq=snap.seq,
        server_time=iso(snap.server_time) or datetime.now(UTC),
        session=session_out(snap.session),
        proposal=proposal_out(snap.proposal) if snap.proposal else None,
        history=[step_out(s) for s in snap.history],
    )
