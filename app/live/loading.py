"""A live session rebuilt from its decision log after a restart (or an eviction).

The replayed learner makes the pending proposal again, identically, so it keeps its id; it keeps
its deadline too while that is still ahead, or gets a fresh countdown when the deadline passed
while the server was down (the proposal never ran, so the supervisor gets a whole window).
"""

from __future__ import annotations

from dataclasses import replace
from datetime import datetime, timedelta

from app.domain import Status
from app.live.session import LiveSession, PendingProposal, Performing
from app.sessions.build import prior_sessions, resume_interaction
from app.store import Store
from app.store.records import Pending


def rebuild(
    store: Store, session_id: str, now: datetime, history_steps: int
) -> tuple[LiveSession, bool] | None:
    """The session from its log, with its pending proposal; ``None`` if it has ended.

    The flag says whether the proposal is a fresh one that must be stored before it is shown.
    """
    info = store.get_session(session_id)  # raises SessionNotFound
    if info.status is Status.ENDED:
        return None
    interaction = resume_interaction(store, session_id)
    history = store.steps(session_id, start=max(0, info.step_count - history_steps))
    setbacks = store.setbacks([session_id, *prior_sessions(store, info)])
    live = LiveSession(info, interaction, history, history_steps, setbacks=setbacks)
    if info.spec.observed:
        latest = store.observations(session_id, latest=1)
        live.latest = latest[0] if latest else None
    if live.waits_for_world and info.step_count > 0 and info.pending is None and history:
        # The last step was stored and its action went out; the world had not answered (or the
        # answer was not stored): the session goes on from there (the service says what it does).
        last = history[-1]
        assert last.proposal_id is not None
        answered = not info.spec.robot.answers
        live.performing = Performing(
            last.step,
            last.proposal_id,
            last.executed_action,
            now,
            delivered=answered,
            done_at=now if answered else None,
            settle_by=now + timedelta(seconds=info.spec.settle_s) if answered else None,
        )
        return live, False
    if not live.can_propose:
        return live, False  # an observed child nobody has coded yet
    live.observe_latest()
    proposal = live.make_proposal(now)
    if info.status is Status.PAUSED:
        live.proposal = replace(proposal, deadline=None)
        return live, False
    if _still_pending(info.pending, proposal, now):
        assert info.pending is not None
        live.proposal = replace(
            proposal, proposed_at=info.pending.proposed_at, deadline=info.pending.deadline
        )
        return live, False
    live.proposal = proposal  # no countdown left (or none stored): a fresh one
    return live, True


def _still_pending(stored: Pending | None, proposal: PendingProposal, now: datetime) -> bool:
    """The stored proposal is the one the log leads to again, and its countdown has time left."""
    return (
        stored is not None
        and stored.proposal_id == proposal.proposal_id
        and stored.deadline is not None
        and stored.deadline > now
    )
