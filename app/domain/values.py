"""The values passed between the layers: what a learner proposes, what a supervisor answers,
what the robot warns about, what the attention guard says."""

from __future__ import annotations

from dataclasses import dataclass

from app.domain.vocabulary import NoticeKind, WarningReason


@dataclass(frozen=True, slots=True)
class Proposal:
    """What a learner proposes for one observation."""

    action: int
    """The proposed action (index into :class:`Action`), the winner of ``scores``."""
    scores: tuple[float, ...]
    """One score per action, as the learner computes it (the paper's MLP outputs, in [-1, 1])."""
    confidence: float
    """How sure the learner is of ``action``, in [0, 1]."""


@dataclass(frozen=True, slots=True)
class Decision:
    """A supervisor's answer to one proposal.

    A supervisor may return a plain action index (a decision taken at once) or ``None`` (it let
    the countdown run out); it returns a ``Decision`` when it wants to say how long it took.
    """

    action: int | None
    """The action the supervisor wants, or ``None`` for no response (the proposal runs)."""
    response_time_ms: float | None = None
    """How long the supervisor took to answer, if known."""


@dataclass(frozen=True, slots=True)
class ProposalWarning:
    """An earlier step in a similar state where the same action went badly."""

    step: int
    session_id: str
    reason: WarningReason
    distance: float
    """Euclidean distance of the two states in the learner's standardised input space."""


@dataclass(frozen=True, slots=True)
class Notice:
    """One thing the attention guard tells the supervisor, and the step at which it came."""

    kind: NoticeKind
    step: int
    message: str


@dataclass(frozen=True, slots=True)
class Attention:
    """The attention guard's figures for a live session (``docs/supervision.md``): over the last
    ``GuardSettings.window`` decided proposals, refusals, good ones refused and rubber stamps; the
    streaks up to the last step; whether the robot asks for a choice; the notices shown."""

    proposals: int
    refusal_rate: float
    good_refused: int | None
    """Overrides of a proposal the child's rule says was right (``None``: an observed child, no rule)."""
    rubber_stamps: int
    rubber_stamp_streak: int
    consecutive_timeouts: int
    asking: bool
    notices: tuple[Notice, ...] = ()
