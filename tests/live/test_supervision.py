"""The supervision rules of a live session: windows, confirmation, warnings, the guard, exclusions."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from datetime import timedelta
from pathlib import Path

import pytest
import torch

from app.domain import Action, DecisionKind, NoticeKind, Status, WarningReason
from app.live.broker import Broker, Event
from app.live.clock import FakeClock
from app.live.errors import Conflict, InvalidRequest
from app.live.service import LiveService
from app.sessions.countdown import scaled_window
from app.sessions.model_files import save_model
from app.sessions.retrain import train, training_data
from app.sessions.warnings import RADIUS
from app.store import StepNotFound, Store
from app.supervisor import paper_rule
from tests.live.conftest import spec
from tests.live.test_service import OTHER
from tests.sessions.helpers import run_session


class RecordingBroker(Broker):
    """The real broker, keeping what was published."""

    def __init__(self) -> None:
        super().__init__()
        self.events: list[Event] = []

    def publish(self, event: Event) -> None:
        self.events.append(event)
        super().publish(event)


def test_scaled_windows_follow_the_confidence(live: LiveService) -> None:
    sid = live.create(
        spec(learner="sparc", countdown_policy="scaled", countdown_min_s=2.0, countdown_max_s=12.0)
    ).id
    seen = []
    for _ in range(6):
        p = live.proposal(sid)
        assert p.window_s == pytest.approx(scaled_window(p.confidence, 2.0, 12.0))
        assert p.deadline == p.proposed_at + timedelta(seconds=p.window_s) and not p.requires_confirmation
        seen.append(p.window_s)
        live.decide(sid, p.proposal_id, OTHER[p.action])
    stored = live.store.steps(sid)
    assert [r.window_s for r in stored] == pytest.approx(seen)
    assert not any(r.requires_confirmation for r in stored)
    assert len(set(seen)) > 1


def test_below_confirm_below_a_proposal_does_not_run_at_its_would_be_deadline(
    live: LiveService, clock: FakeClock
) -> None:
    sid = live.create(spec(confirm_below=0.5)).id  # the random learner's confidence is 1/3
    p = live.proposal(sid)
    assert p.requires_confirmation and p.window_s is None and p.deadline is None
    clock.advance(3.5)  # a fixed 3 s countdown would have run it by now
    assert live.expire_due() == 0 and live.get(sid).step_count == 0
    out = live.decide(sid, p.proposal_id, None)
    assert out.step.decision is DecisionKind.ACCEPTED and out.step.requires_confirmation
    assert live.store.steps(sid)[0].window_s is None and live.store.steps(sid)[0].requires_confirmation


def test_the_guard_pauses_a_session_nobody_supervises(
    make_live: Callable[..., LiveService], clock: FakeClock
) -> None:
    live = make_live()
    sid = live.create(spec(guard={"pause_after_timeouts": 3})).id
    for _ in range(3):
        clock.advance(3.0)
        assert live.expire_due() == 1
    info = live.get(sid)
    assert info.status is Status.PAUSED and info.step_count == 3
    assert info.attention is not None and info.attention.consecutive_timeouts == 3
    (notice,) = info.attention.notices
    assert notice.kind is NoticeKind.UNSUPERVISED and notice.step == 2
    assert "Nobody seems to be supervising" in notice.message
    assert live.snapshot(sid).proposal is None
    clock.advance(60)
    assert live.expire_due() == 0  # paused: nothing more runs
    # A restart remembers why it paused.
    again = make_live()
    assert again.get(sid).attention.notices[0].kind is NoticeKind.UNSUPERVISED  # type: ignore[union-attr]
    resumed = again.resume(sid)
    assert resumed.attention is not None and resumed.attention.notices == ()
    assert resumed.attention.consecutive_timeouts == 0
    clock.advance(3.0)
    assert again.expire_due() == 1 and again.get(sid).status is Status.RUNNING  # counting from none again


def test_a_guard_set_to_zero_never_pauses(live: LiveService, clock: FakeClock) -> None:
    sid = live.create(spec(guard={"pause_after_timeouts": 0})).id
    for _ in range(15):
        clock.advance(3.0)
        live.expire_due()
    assert live.get(sid).status is Status.RUNNING and live.get(sid).step_count == 15


def test_rubber_stamps_get_a_notice_and_a_real_look_clears_it(live: LiveService) -> None:
    sid = live.create(spec(guard={"rubber_stamp_streak": 3})).id
    for i in range(3):
        p = live.proposal(sid)
        live.decide(sid, p.proposal_id, None, response_time_ms=100)
        figures = live.get(sid).attention
        assert figures is not None and figures.rubber_stamp_streak == i + 1
    (notice,) = live.get(sid).attention.notices  # type: ignore[union-attr]
    assert notice.kind is NoticeKind.RUBBER_STAMPS and notice.step == 2 and "under 300 ms" in notice.message
    live.decide(sid, live.proposal(sid).proposal_id, None, response_time_ms=900)
    figures = live.get(sid).attention
    assert figures is not None and figures.notices == () and figures.rubber_stamps == 3


def test_many_refusals_make_the_robot_ask(live: LiveService, clock: FakeClock) -> None:
    sid = live.create(spec(guard={"window": 4, "ask_above_refusal": 0.75})).id
    for _ in range(4):
        p = live.proposal(sid)
        assert not p.requires_confirmation
        live.decide(sid, p.proposal_id, OTHER[p.action])
    p = live.proposal(sid)
    assert p.requires_confirmation and p.deadline is None
    figures = live.get(sid).attention
    assert figures is not None and figures.asking and figures.refusal_rate == 1.0
    assert [n.kind for n in figures.notices] == [NoticeKind.ASKING]
    clock.advance(10)
    assert live.expire_due() == 0
    for _ in range(2):  # accepted: the refusal rate falls to 2/4 and the countdown comes back
        live.decide(sid, live.proposal(sid).proposal_id, None)
    assert not live.proposal(sid).requires_confirmation


def test_good_proposals_refused_are_counted_by_the_childs_rule(live: LiveService) -> None:
    sid = live.create(spec(seed=3)).id
    good = 0
    for _ in range(30):
        p = live.proposal(sid)
        good += p.action == paper_rule(p.state, 0.6, 0.6)
        live.decide(sid, p.proposal_id, OTHER[p.action])
    figures = live.get(sid).attention
    assert figures is not None and figures.proposals == 20 and figures.refusal_rate == 1.0
    history = live.store.steps(sid)[-20:]
    assert figures.good_refused == sum(r.proposed_action == paper_rule(r.state, 0.6, 0.6) for r in history)
    assert good > 0


def test_warnings_name_an_earlier_setback_of_the_same_action_nearby(live: LiveService) -> None:
    sid = live.create(spec(seed=5)).id
    warned = []
    for _ in range(150):
        p = live.proposal(sid)
        warned += [(p, w) for w in p.warnings]
        live.decide(sid, p.proposal_id, OTHER[p.action])
    assert warned, "every proposal was overridden: some later ones should come with a warning"
    steps = live.store.steps(sid)
    for p, w in warned:
        assert w.session_id == sid and w.step < p.step and w.distance <= RADIUS
        earlier = steps[w.step]
        if w.reason is WarningReason.OVERRIDDEN:
            assert earlier.decision is DecisionKind.OVERRIDDEN and earlier.proposed_action == p.action
        else:
            assert earlier.reward < 0 and earlier.executed_action == p.action
    assert {w.reason for _p, w in warned} == set(WarningReason)


def test_warnings_draw_on_the_models_prior_sessions(
    make_live: Callable[..., LiveService], make_store: Callable[[], Store], tmp_path: Path
) -> None:
    store = make_store()
    earlier, _ = run_session(store, spec(name="earlier", learner="sparc", seed=1), 60, live=False)
    model = train(training_data(store, [earlier]), learner="sparc", seed=0)
    path = save_model(model, tmp_path / "m.pt", metadata={"sessions": [earlier.id]})
    setbacks = store.setbacks([earlier.id])
    live = make_live()
    sid = live.create(spec(learner="sparc", pretrained=str(path))).id
    session = live.registry.get(sid)
    assert session is not None and len(session.warnings) == sum(len(_kinds(r)) for _sid, r in setbacks) > 0
    live.stop()
    path.unlink()  # after a restart they come from the session's own copy of the model
    again = make_live()
    again.get(sid)
    reloaded = again.registry.get(sid)
    assert reloaded is not None and len(reloaded.warnings) == len(session.warnings)


def _kinds(record: object) -> list[object]:
    from app.sessions.warnings import setbacks_of

    return setbacks_of(record)  # type: ignore[arg-type]


def test_exclusion_queues_the_forgetting_and_is_idempotent(live: LiveService) -> None:
    broker = live.broker = RecordingBroker()
    sid = live.create(spec(learner="sparc")).id
    for _ in range(4):
        p = live.proposal(sid)
        live.decide(sid, p.proposal_id, OTHER[p.action])
    first = live.exclude(sid, 1, "  pressed the wrong key  ")
    assert (
        first.learner_forgets
        and first.step.excluded
        and first.step.exclusion_reason == "pressed the wrong key"
    )
    session = live.registry.get(sid)
    assert session is not None and session.interaction.forgetting == (1,)
    assert [e.kind for e in broker.events][-1] == "exclusion"
    again = live.exclude(sid, 1, "another reason")
    assert again.step == first.step and session.interaction.forgetting == (1,)
    assert [e.kind for e in broker.events].count("exclusion") == 1
    assert [r.excluded for r in live.snapshot(sid).history] == [False, True, False, False]
    with pytest.raises(Conflict, match="step 4 is the pending proposal: it has not run yet"):
        live.exclude(sid, 4, "r")
    with pytest.raises(StepNotFound, match="has no step 40: it has run steps 0 to 3"):
        live.exclude(sid, 40, "r")
    for bad in ("", "   ", "x" * 501):
        with pytest.raises(InvalidRequest, match="reason must be 1 to 500 characters"):
            live.exclude(sid, 2, bad)
    assert live.store.steps(sid, excluded_only=True) == [first.step]


def test_after_a_restart_the_learner_forgets_the_same(make_live: Callable[..., LiveService]) -> None:
    first = make_live()
    sid = first.create(spec(learner="sparc", seed=2)).id
    for i in range(12):
        p = first.proposal(sid)
        first.decide(sid, p.proposal_id, OTHER[p.action] if i % 3 else None)
        if i == 6:
            first.exclude(sid, 3, "slip")
    first.exclude(sid, 10, "slip")
    live_session = first.registry.get(sid)
    assert live_session is not None
    first.stop()
    second = make_live()
    assert second.proposal(sid).proposal_id == f"{sid}:12"
    reloaded = second.registry.get(sid)
    assert (
        reloaded is not None
        and reloaded.interaction.forgetting == live_session.interaction.forgetting == (10,)
    )
    a, b = live_session.interaction.learner.state_dict(), reloaded.interaction.learner.state_dict()
    assert torch.equal(a["params"], b["params"]) and torch.equal(a["replay"]["obs"], b["replay"]["obs"])


def test_a_learner_that_cannot_forget_says_so(live: LiveService) -> None:
    sid = live.create(spec(learner="paper")).id
    live.decide(sid, live.proposal(sid).proposal_id, None)
    out = live.exclude(sid, 0, "r")
    assert out.step.excluded and not out.learner_forgets
    live.end(sid)
    ended = live.exclude(sid, 0, "again")
    assert ended.step == out.step and not ended.learner_forgets


def test_proposals_and_steps_carry_their_window(live: LiveService, clock: FakeClock) -> None:
    sid = live.create(spec()).id
    p = live.proposal(sid)
    assert (p.window_s, p.countdown_s, p.requires_confirmation, p.warnings) == (3.0, 3.0, False, ())
    clock.advance(3.0)
    live.expire_due()
    (record,) = live.store.steps(sid)
    assert record.decision is DecisionKind.TIMED_OUT and record.window_s == 3.0
    assert live.get(sid).attention.consecutive_timeouts == 1  # type: ignore[union-attr]
    assert isinstance(Action(record.executed_action), Action)


def test_a_streams_step_events_carry_the_guards_figures_as_of_their_step(live: LiveService) -> None:
    """Built only for a session someone follows (the events of an unfollowed one go nowhere)."""
    sid = live.create(spec(countdown_s=None)).id
    for _ in range(2):  # nobody follows yet
        pending = live.registry.get(sid).proposal  # type: ignore[union-attr]
        live.decide(sid, pending.proposal_id, None)  # type: ignore[union-attr]

    async def follow() -> list[Event]:
        sub = live.broker.subscribe(sid)
        for answer in (None, "waving", None):
            pending = live.registry.get(sid).proposal  # type: ignore[union-attr]
            live.decide(sid, pending.proposal_id, answer)  # type: ignore[union-attr]
        events = [await sub.get() for _ in range(6)]
        sub.close()
        return events

    steps = [e.data for e in asyncio.run(follow()) if isinstance(e, Event) and e.kind == "step"]
    assert [record.step for record, _ in steps] == [2, 3, 4]
    assert [info.attention.proposals for _, info in steps] == [3, 4, 5]
    assert steps[-1][1].attention == live.get(sid).attention
