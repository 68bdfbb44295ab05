"""Study sessions end themselves when they reach their steps: the :class:`StudySteps` policy.

The live service the server runs is built with it (``app/web/lifespan.py``): after each committed
step it looks up whether the session is a study session (``study_sessions.steps``, cached) and,
when the session has run that many steps, has the service end it under the same lock, before
anyone can answer the proposal that followed (the decision's answer then has no next proposal;
the pages get the ``status`` event that says it ended).
"""

from __future__ import annotations

from app.domain import Status
from app.engine import StepRecord
from app.live.policies import Policy
from app.live.session import LiveSession
from app.store import Store


class StudySteps(Policy):
    """A study session ends at its steps."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self._limits: dict[str, int | None] = {}
        """The steps each session ends at (``None``: not a study session), read from the store once
        per session; a plain dict: each read and write of one key is atomic."""

    def limit(self, session_id: str, steps: int) -> None:
        """Tell the policy a new study session's steps (they are stored too)."""
        self._limits[session_id] = steps

    def step_limit(self, session_id: str) -> int | None:
        """The steps a session ends at (``None``: not a study session)."""
        if session_id not in self._limits:
            tie = self.store.studies.session(session_id)
            self._limits[session_id] = None if tie is None else tie.steps
        return self._limits[session_id]

    def after_step(self, live: LiveSession, record: StepRecord) -> Status | None:
        """End the session once it has run its steps."""
        limit = self.step_limit(live.id)
        return Status.ENDED if limit is not None and live.stored.step_count >= limit else None

    def dropped(self, session_id: str) -> None:
        """Forget an ended session's limit."""
        self._limits.pop(session_id, None)
