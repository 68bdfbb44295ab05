"""A trainee's progress across sessions: agreement with the expert, interventions, response time.

One row per session of theirs with at least one step, oldest first. The agreement needs only the
log and the expert's choices (stored, or derived for old steps): no rerun, so a long history is
cheap to read (``docs/coaching.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import numpy as np

from app.domain import DecisionKind, DecisionQuality
from app.sessions.attended import LeftOut, persons_steps
from app.sessions.coaching import coach
from app.store import Store


@dataclass(frozen=True, slots=True)
class SessionProgress:
    """One session's figures on the progress view."""

    session_id: str
    name: str
    created_at: datetime
    profile: str
    steps: int
    agreement: float
    """Share of steps where what ran was the expert's choice."""
    interventions_per_100: float
    """Overrides per 100 steps (the paper's intervention ratio, times 100)."""
    median_response_ms: float | None
    """Median response time of the explicit decisions (accepts and overrides); ``None``: none."""
    left_out: tuple[LeftOut, ...] = ()
    """The steps not counted as the person's, by reason; ``steps`` and the figures count the others."""


def progress(store: Store, owner: str) -> list[SessionProgress]:
    """The figures of each of ``owner``'s sessions with steps, oldest first."""
    out = []
    for info in store.list_sessions(owner=owner):
        if info.step_count == 0:
            continue
        every = store.steps(info.id)
        stored = store.expert_actions(info.id)[: len(every)]
        experts = dict(zip((r.step for r in every), stored, strict=False))
        records, left_out = persons_steps(every)
        if not records:
            continue
        known = [experts.get(r.step) for r in records] if len(stored) == len(every) else None
        coached = coach(records, info.spec, known)
        right = sum(s.quality is DecisionQuality.RIGHT for s in coached)
        explicit = (DecisionKind.ACCEPTED, DecisionKind.OVERRIDDEN)
        times = [
            r.response_time_ms for r in records if r.decision in explicit and r.response_time_ms is not None
        ]
        out.append(
            SessionProgress(
                session_id=info.id,
                name=info.spec.name,
                created_at=info.created_at,
                profile=info.spec.profile.value,
                steps=len(records),
                agreement=right / len(records),
                interventions_per_100=100 * sum(r.intervened for r in records) / len(records),
                median_response_ms=float(np.median(times)) if times else None,
                left_out=left_out,
            )
        )
    return out
