"""Nothing runs unattended; every step records how it was decided and whether a page watched it."""

from __future__ import annotations

from collections.abc import Callable

from app.domain import NoticeKind, Status, StepInput
from app.live.clock import FakeClock
from app.live.presence import Presence, Unattended
from app.live.service import LiveService
from tests.live.conftest import spec

#: The attention guard's own pause after time-outs in a row is not what is tested here.
QUIET = {"pause_after_timeouts": 0}


def attended(make_live: Callable[..., LiveService]) -> LiveService:
    presence = Presence()
    return make_live(policies=[Unattended(presence)], presence=presence)


def test_the_creator_is_there_for_the_first_proposal_and_nobody_for_the_next(
    make_live: Callable[..., LiveService], clock: FakeClock
) -> None:
    live = attended(make_live)
    info = live.create(spec(countdown_s=3.0, guard=QUIET), owner="ada")
    clock.advance(3.0)
    assert live.expire_due() == 1  # the first proposal was handed to whoever created the session
    first = live.history(info.id)[0]
    assert (first.input, first.watched) == (StepInput.TIMER, None)  # no page was ever open
    clock.advance(3.0)
    assert live.expire_due() == 0  # nobody is there for the second: it does not run
    paused = live.get(info.id)
    assert (paused.status, paused.step_count) == (Status.PAUSED, 1)
    notices = [n for n in paused.attention.notices if n.kind is NoticeKind.UNATTENDED]
    assert len(notices) == 1 and notices[0].step == 1 and "no page" in notices[0].message
    live.resume(info.id)  # someone is back: the notice goes, the proposal runs at its deadline
    assert not [n for n in live.get(info.id).attention.notices if n.kind is NoticeKind.UNATTENDED]
    clock.advance(3.0)
    assert live.expire_due() == 1


def test_a_visible_page_lets_the_countdown_run_and_a_hidden_one_does_not(
    make_live: Callable[..., LiveService], clock: FakeClock
) -> None:
    live = attended(make_live)
    info = live.create(spec(countdown_s=3.0, guard=QUIET), owner="ada")
    live.presence.page_opened(info.id, "tab1")
    clock.advance(3.0)
    live.expire_due()
    clock.advance(3.0)
    assert live.expire_due() == 1  # nobody fetched it, but a page shows it
    assert [(r.input, r.watched) for r in live.history(info.id)] == [(StepInput.TIMER, True)] * 2
    assert live.presence.page_visible(info.id, "tab1", False)
    clock.advance(3.0)
    assert live.expire_due() == 0 and live.get(info.id).status is Status.PAUSED


def test_a_closed_page_runs_nothing_more(make_live: Callable[..., LiveService], clock: FakeClock) -> None:
    live = attended(make_live)
    info = live.create(spec(countdown_s=3.0, guard=QUIET), owner="ada")
    live.presence.page_opened(info.id, "tab1")
    proposal = live.proposal(info.id)
    live.decide(info.id, proposal.proposal_id, None, input=StepInput.KEY, decided_by="ada")
    live.presence.page_closed(info.id, "tab1")
    for _ in range(6):  # 18 s with the tab closed
        clock.advance(3.0)
        live.expire_due()
    steps = live.history(info.id)
    assert [(r.input, r.watched) for r in steps] == [(StepInput.KEY, True)]
    assert live.get(info.id).status is Status.PAUSED


def test_an_api_stream_or_a_fetched_proposal_keeps_it_running(
    make_live: Callable[..., LiveService], clock: FakeClock
) -> None:
    live = attended(make_live)
    info = live.create(spec(countdown_s=3.0, guard=QUIET), owner="ada")
    live.presence.follower_opened(info.id)
    for _ in range(3):
        clock.advance(3.0)
        assert live.expire_due() == 1
    live.presence.follower_closed(info.id)
    live.presence.fetched(info.id, live.proposal(info.id).proposal_id)
    clock.advance(3.0)
    assert live.expire_due() == 1  # that proposal was fetched
    clock.advance(3.0)
    assert live.expire_due() == 0  # the next one was not
    assert [r.watched for r in live.history(info.id)] == [None] * 4


def test_a_decision_says_how_it_came(live: LiveService) -> None:
    info = live.create(spec(countdown_s=None), owner="ada")
    for how in (StepInput.KEY, StepInput.POINTER, StepInput.API):
        live.decide(info.id, live.proposal(info.id).proposal_id, None, input=how)
    assert [r.input for r in live.history(info.id)] == [StepInput.KEY, StepInput.POINTER, StepInput.API]


def test_the_countdown_starts_when_a_page_draws_the_proposal(live: LiveService, clock: FakeClock) -> None:
    info = live.create(spec(countdown_s=4.0), owner="ada")
    made = live.proposal(info.id)
    clock.advance(1.5)  # the page took this long to draw it
    shown = live.shown(info.id, made.proposal_id)
    assert shown is not None and shown.shown_at is not None and shown.deadline is not None
    assert (shown.deadline - shown.shown_at).total_seconds() == made.window_s  # the whole window
    assert shown.deadline > made.deadline  # type: ignore[operator]
    clock.advance(1.0)
    assert live.shown(info.id, made.proposal_id) is None  # a second page's report changes nothing
    assert live.proposal(info.id).deadline == shown.deadline
    outcome = live.decide(info.id, made.proposal_id, None)
    elapsed_ms = (outcome.step.decided_at - shown.shown_at).total_seconds() * 1000  # type: ignore[operator]
    assert outcome.step.response_time_ms == elapsed_ms  # measured from the drawing, not the proposal
    assert outcome.step.proposed_at == made.proposed_at


def test_a_late_drawn_report_changes_nothing(live: LiveService, clock: FakeClock) -> None:
    info = live.create(spec(countdown_s=2.0), owner="ada")
    made = live.proposal(info.id)
    clock.advance(2.5)  # past the deadline: the proposal is the timer's
    assert live.shown(info.id, made.proposal_id) is None
    assert live.shown(info.id, f"{info.id}:7") is None  # not the pending proposal
    assert live.proposal(info.id).deadline == made.deadline
    assert live.expire_due() == 1
