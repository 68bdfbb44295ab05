"""What a page needs to draw a live session from scratch (the first event of every stream)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from app.engine import StepRecord
from app.live.session import PendingProposal, Performing
from app.store import Observation, SessionInfo


@dataclass(frozen=True, slots=True)
class Snapshot:
    """Everything a page needs to draw a session from scratch, as of event ``seq``."""

    seq: int
    session: SessionInfo
    proposal: PendingProposal | None
    history: list[StepRecord]
    server_time: datetime
    performing: Performing | None = None
    """The last step's action while it is out in the world (``docs/robots.md``)."""
    latest: Observation | None = None
    """An observed child's latest observation."""
