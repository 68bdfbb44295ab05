"""One session's state machine, with no threads, clock or database: every rule given the time."""

from __future__ import annotations

from dataclasses import replace
from datetime import UTC, datetime, timedelta

import pytest

from app.domain import Action, Decision, SessionSpec, Status
from app.live.errors import Conflict, TooLate
from app.live.session import REMEMBERED_DECISIONS, LiveSession, proposal_id_for, step_of
from app.sessions.build import build_interaction
from app.store import SessionInfo

T0 = datetime(2027, 1, 15, 8, 0, tzinfo=UTC)


def session(countdown_s: float | None = 3.0, status: Status = Status.RUNNING) -> LiveSession:
    spec = SessionSpec(name="s", learner="random", seed=3, countdown_s=countdown_s)
    info = SessionInfo("sid", spec, status, T0, None, 0, 0)
    return LiveSession(info, build_interaction(spec), (), 10)


@pytest.mark.parametrize(
    ("proposal_id", "step"),
    [
        ("sid:0", 0),
        ("sid:12", 12),
        ("sid:012", None),
        ("sid:+1", None),
        ("sid:٠", None),
        ("sid:", None),
        ("other:1", None),
        ("sid:1:2", None),
        ("sid:-1", None),
    ],
)
def test_only_canonical_proposal_ids_name_a_step(proposal_id: str, step: int | None) -> None:
    assert step_of("sid", proposal_id) == step
    if step is not None:
        assert proposal_id_for("sid", step) == proposal_id


def test_a_proposal_has_an_absolute_deadline_and_is_due_at_it() -> None:
    live = session()
    p = live.make_proposal(T0)
    assert (p.proposal_id, p.step, p.proposed_at, p.deadline) == ("sid:0", 0, T0, T0 + timedelta(seconds=3))
    assert isinstance(p.action, Action) and len(p.scores) == 3
    live.proposal = p
    assert not live.due(T0 + timedelta(seconds=2.999))
    assert live.due(T0 + timedelta(seconds=3))


def test_without_a_countdown_or_while_paused_nothing_is_due() -> None:
    live = session(countdown_s=None)
    live.proposal = live.make_proposal(T0)
    assert live.proposal.deadline is None and not live.due(T0 + timedelta(days=1))
    paused = session(status=Status.PAUSED)
    paused.proposal = paused.make_proposal(T0)
    assert not paused.due(T0 + timedelta(days=1))


def test_resuming_keeps_the_proposal_and_gives_it_a_fresh_window() -> None:
    live = session()
    live.proposal = replace(live.make_proposal(T0), deadline=None)
    later = T0 + timedelta(minutes=5)
    again = live.restarted(later)
    assert again.proposal_id == live.proposal.proposal_id and again.action == live.proposal.action
    assert (again.proposed_at, again.deadline) == (later, later + timedelta(seconds=3))


def test_a_decision_answers_the_pending_proposal_only_before_its_deadline() -> None:
    live = session()
    live.proposal = live.make_proposal(T0)
    just_before = T0 + timedelta(seconds=2.999)
    assert live.check_pending("sid:0", just_before) is live.proposal
    with pytest.raises(Conflict, match="not pending.*step 0"):
        live.check_pending("sid:1", just_before)
    with pytest.raises(TooLate, match="too late: this step timed out at 08:00:03"):
        live.check_pending("sid:0", T0 + timedelta(seconds=3))  # the deadline itself is too late
    live.info = replace(live.info, status=Status.PAUSED)
    with pytest.raises(Conflict, match="paused"):
        live.check_pending("sid:0", just_before)


def test_without_a_countdown_a_decision_is_never_too_late() -> None:
    live = session(countdown_s=None)
    live.proposal = live.make_proposal(T0)
    assert live.check_pending("sid:0", T0 + timedelta(days=3)) is live.proposal


def test_execute_fills_the_live_fields_and_committed_remembers_the_outcome() -> None:
    live = session()
    live.proposal = live.make_proposal(T0)
    decided = T0 + timedelta(seconds=1)
    other = Action((int(live.proposal.action) + 1) % 3)
    record, nxt = live.execute(Decision(int(other), 1000.0), decided)
    assert (record.proposal_id, record.proposed_at, record.deadline, record.decided_at) == (
        "sid:0",
        T0,
        T0 + timedelta(seconds=3),
        decided,
    )
    assert record.executed_action == other and record.intervened
    assert (nxt.step, nxt.proposed_at, nxt.deadline) == (1, decided, decided + timedelta(seconds=3))
    outcome = live.committed(record, nxt, replace(live.info, step_count=1, interventions=1))
    assert live.proposal is nxt and list(live.history) == [record] and live.info.step_count == 1
    assert live.repeat("sid:0", other) is outcome  # an identical repeat: the same outcome
    with pytest.raises(Conflict, match="already decided.*overridden with"):
        live.repeat("sid:0", None)  # accepting now is another decision
    assert live.repeat("sid:1", None) is None


def test_a_timed_out_step_refuses_every_later_decision_in_words() -> None:
    live = session()
    live.proposal = live.make_proposal(T0)
    record, nxt = live.execute(Decision(None), T0 + timedelta(seconds=3))
    live.committed(record, nxt, live.info)
    for requested in (None, record.proposed_action):
        with pytest.raises(Conflict, match="too late.*timed out.*passive acceptance"):
            live.repeat("sid:0", requested)


def test_only_the_last_decisions_are_remembered() -> None:
    live = session(countdown_s=None)
    live.proposal = live.make_proposal(T0)
    for _ in range(REMEMBERED_DECISIONS + 5):
        record, nxt = live.execute(Decision(None), T0)
        live.committed(record, nxt, live.info)
    assert len(live.decided) == REMEMBERED_DECISIONS and "sid:0" not in live.decided
    assert f"sid:{REMEMBERED_DECISIONS + 4}" in live.decided
    assert len(live.history) == 10  # the recent history has its own size
