"""What the live layer hands out: plain, immutable views of proposals, decisions and steps."""

from __future__ import annotations

from dataclasses import dataclass, field

from app.domain import ACTION_NAMES, STATE_NAMES


def state_dict(state: tuple[float, ...] | list[float]) -> dict[str, float]:
    """(performance, engagement, motivation) as a dict keyed by name."""
    return {name: float(v) for name, v in zip(STATE_NAMES, state, strict=True)}


def scores_dict(scores: tuple[float, ...] | list[float]) -> dict[str, float]:
    """One score per action, keyed by the action's name."""
    return {name: float(v) for name, v in zip(ACTION_NAMES, scores, strict=True)}


@dataclass(frozen=True, slots=True)
class ProposalView:
    """The pending proposal of a session, with its absolute deadline (``None``: no countdown)."""

    proposal_id: str
    step: int
    state: dict[str, float]
    action: str
    scores: dict[str, float]
    confidence: float
    proposed_at: float
    deadline: float | None
    countdown_s: float | None


@dataclass(frozen=True, slots=True)
class StepView:
    """One executed step, as the charts and the step table need it."""

    step: int
    proposal_id: str
    state: dict[str, float]
    proposed_action: str
    scores: dict[str, float]
    confidence: float
    decision: str
    executed_action: str
    intervened: bool
    state_after: dict[str, float]
    decided_at: float | None
    response_time_ms: float | None
    interventions: int
    """Cumulative interventions up to and including this step."""
    proposed_counts: dict[str, int]
    """Cumulative proposals per action up to and including this step (the paper's figure 5)."""


@dataclass(frozen=True, slots=True)
class DecisionView:
    """The outcome of a decision (or of a time-out) and the proposal that follows it."""

    step: StepView
    next_proposal: ProposalView | None
    requested_action: str | None = field(default=None)
    """What the supervisor asked for (``None``: accept, or nothing when the proposal timed out)."""
