"""What the store hands out about a session: its record and the pending proposal it keeps.

A step is the engine's :class:`~app.engine.StepRecord`, written and read back as it is; a
session's settings are the domain's :class:`~app.domain.SessionSpec`. Only what the database adds
is declared here: a session's status, counters and times, and the durable part of its pending
proposal (id, step, times), which a restart needs to keep the countdown where it was.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Protocol

from app.domain import Attention, Notice, ObservedBy, SessionSpec, Status


class PendingLike(Protocol):
    """Anything with a pending proposal's durable fields (the live layer's proposal is one)."""

    @property
    def proposal_id(self) -> str: ...

    @property
    def step(self) -> int: ...

    @property
    def proposed_at(self) -> datetime: ...

    @property
    def deadline(self) -> datetime | None: ...


@dataclass(frozen=True, slots=True)
class Pending:
    """The durable part of a proposal awaiting a decision, as the session row keeps it."""

    proposal_id: str
    step: int
    proposed_at: datetime
    deadline: datetime | None
    """``None``: no countdown (or paused)."""

    @classmethod
    def of(cls, pending: PendingLike) -> Pending:
        """The stored fields of any pending proposal."""
        return cls(pending.proposal_id, pending.step, pending.proposed_at, pending.deadline)


@dataclass(frozen=True, slots=True)
class SessionInfo:
    """A stored session: its settings, where it is, its counters and its pending proposal."""

    id: str
    spec: SessionSpec
    status: Status
    created_at: datetime
    ended_at: datetime | None
    step_count: int
    """Steps executed (and stored) so far; the next step's index."""
    interventions: int
    pending: Pending | None = None
    """The proposal awaiting a decision, as committed (``None`` between sessions' steps)."""
    owner: str | None = None
    """The username of who created it; ``None`` for batch runs and sessions from before accounts."""
    notice: Notice | None = None
    """Why a paused session paused, when it was not the supervisor's doing (nobody there, an
    emergency stop, the robot): kept with it so that a restart says it again; ``None``: running."""
    observers: tuple[str, ...] = ()
    """Who the owner gave the session to, to code its child on the observer page (usernames)."""
    attention: Attention | None = None
    """The attention guard's figures: filled by the live layer (``dataclasses.replace``), never
    stored; ``None`` for a session that is not live."""

    @property
    def name(self) -> str:
        """The session's name."""
        return self.spec.name

    @property
    def pending_proposal_id(self) -> str | None:
        """The id of the pending proposal, if any."""
        return None if self.pending is None else self.pending.proposal_id

    @property
    def intervention_rate(self) -> float:
        """Interventions per executed step (0 before the first)."""
        return self.interventions / self.step_count if self.step_count else 0.0


@dataclass(frozen=True, slots=True)
class Observation:
    """One observation of an observed child, as it came (``docs/robots.md``)."""

    at: datetime
    state: tuple[float, float, float]
    """(performance, engagement, motivation), each in [0, 1]."""
    source: ObservedBy
    coder: str | None = None
    """Who coded it: the observer's username, or the name a sensor gave."""
