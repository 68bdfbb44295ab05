"""The live rules without HTTP: countdown, decisions, time-outs, pause/resume/end, restart."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable

import pytest

from app.domain import Action
from app.live.clock import FakeClock, SystemClock
from app.live.errors import Conflict, InvalidRequest, TooLate
from app.live.service import LiveService
from app.sessions.coaching import expert_action
from app.store import SessionNotFound
from tests.live.conftest import spec

OTHER = {
    Action.ENCOURAGEMENT: Action.WAVING,
    Action.WAVING: Action.PROPOSITION,
    Action.PROPOSITION: Action.ENCOURAGEMENT,
}


def test_create_makes_a_proposal_with_a_server_deadline(live: LiveService, clock: FakeClock) -> None:
    info = live.create(spec())
    p = live.proposal(info.id)
    assert p.proposal_id == f"{info.id}:0" and p.step == 0
    assert p.proposed_at.timestamp() == clock.now() and p.deadline.timestamp() == pytest.approx(
        clock.now() + 3.0
    )
    assert len(p.scores) == 3 and isinstance(p.action, Action)
    assert live.get(info.id).pending_proposal_id == p.proposal_id
    assert live.store.get_session(info.id).pending_proposal_id == p.proposal_id


def test_accept_and_override(live: LiveService) -> None:
    sid = live.create(spec()).id
    p0 = live.proposal(sid)
    accepted = live.decide(sid, p0.proposal_id, None)
    assert accepted.step.decision == "accepted" and not accepted.step.intervened
    assert accepted.step.executed_action == p0.action
    assert accepted.next_proposal is not None and accepted.next_proposal.step == 1
    p1 = accepted.next_proposal
    overridden = live.decide(sid, p1.proposal_id, OTHER[p1.action])
    assert overridden.step.decision == "overridden" and overridden.step.intervened
    assert overridden.step.executed_action == OTHER[p1.action]
    info = live.get(sid)
    assert (info.step_count, info.interventions) == (2, 1)
    assert [r.decision for r in live.store.steps(sid)] == ["accepted", "overridden"]


def test_each_step_is_stored_with_the_experts_choice(live: LiveService) -> None:
    # The live layer gives the store the expert's choice (coaching.expert_action); the store keeps it.
    sid = live.create(spec(profile="asymmetric")).id
    for i in range(12):
        p = live.proposal(sid)
        live.decide(sid, p.proposal_id, None if i % 3 else OTHER[p.action])
    records, info = live.store.steps(sid), live.get(sid)
    assert live.store.expert_actions(sid) == [expert_action(r.state, info.spec) for r in records]


def test_explicit_proposed_action_is_an_acceptance(live: LiveService) -> None:
    sid = live.create(spec()).id
    p = live.proposal(sid)
    assert live.decide(sid, p.proposal_id, p.action).step.decision == "accepted"


def test_identical_repeat_returns_the_same_outcome(live: LiveService) -> None:
    sid = live.create(spec()).id
    p = live.proposal(sid)
    first = live.decide(sid, p.proposal_id, OTHER[p.action])
    assert live.decide(sid, p.proposal_id, OTHER[p.action]) is first
    assert live.get(sid).step_count == 1


def test_accept_repeated_as_explicit_action_is_identical(live: LiveService) -> None:
    sid = live.create(spec()).id
    p = live.proposal(sid)
    first = live.decide(sid, p.proposal_id, None)
    assert live.decide(sid, p.proposal_id, p.action) is first


def test_a_different_decision_on_a_decided_proposal_conflicts(live: LiveService) -> None:
    sid = live.create(spec()).id
    p = live.proposal(sid)
    live.decide(sid, p.proposal_id, None)
    with pytest.raises(Conflict, match="already decided.*accepted"):
        live.decide(sid, p.proposal_id, OTHER[p.action])
    assert live.get(sid).step_count == 1


def test_the_deadline_runs_the_proposal(live: LiveService, clock: FakeClock) -> None:
    sid = live.create(spec()).id
    p = live.proposal(sid)
    clock.advance(2.9)
    assert live.expire_due() == 0 and live.proposal(sid).proposal_id == p.proposal_id
    clock.advance(0.2)
    assert live.expire_due() == 1  # the timer's work (it runs it on a live worker)
    nxt = live.proposal(sid)
    assert nxt.step == 1 and nxt.proposed_at == p.deadline  # decided at the deadline
    row = live.store.steps(sid)[0]
    assert row.decision == "timed_out" and not row.intervened and row.proposal_id == p.proposal_id
    assert row.decided_at == p.deadline
    with pytest.raises(Conflict, match="timed out.*passive acceptance"):
        live.decide(sid, p.proposal_id, None)


def test_a_late_decision_is_too_late_before_the_timer_runs_and_after(
    live: LiveService, clock: FakeClock
) -> None:
    sid = live.create(spec()).id
    p = live.proposal(sid)
    clock.advance(3.0)  # the deadline has come; the timer has not run yet
    with pytest.raises(TooLate, match="too late: this step timed out at .* runs \\(a passive acceptance\\)"):
        live.decide(sid, p.proposal_id, OTHER[p.action])
    assert live.store.steps(sid) == [] and live.proposal(sid) == p  # refused: nothing changed
    assert live.expire_due() == 1
    assert live.store.steps(sid)[0].decision == "timed_out"
    with pytest.raises(Conflict, match="too late: this step timed out"):
        live.decide(sid, p.proposal_id, OTHER[p.action])  # the same answer once it ran


def test_reads_never_run_a_time_out(live: LiveService, clock: FakeClock) -> None:
    sid = live.create(spec()).id
    p = live.proposal(sid)
    clock.advance(10.0)  # three deadlines' worth: only the timer may act on them

    async def read_everything() -> list[object]:
        sub = live.broker.subscribe(sid)
        for read in (live.get, live.proposal, live.snapshot, live.history):
            await asyncio.to_thread(read, sid)
        await asyncio.to_thread(live.list_sessions)
        seen = []
        while not sub.queue.empty():
            seen.append(sub.queue.get_nowait())
        sub.close()
        return seen

    assert asyncio.run(read_everything()) == []  # no event
    assert live.store.get_session(sid).step_count == 0 and live.get(sid).step_count == 0
    assert live.proposal(sid) == p and live.snapshot(sid).proposal == p


def test_expire_due_applies_every_due_time_out(live: LiveService, clock: FakeClock) -> None:
    a = live.create(spec(name="a")).id
    b = live.create(spec(name="b", countdown_s=10.0)).id
    clock.advance(3.5)
    assert live.expire_due() == 1
    assert live.store.get_session(a).step_count == 1
    assert live.store.get_session(b).step_count == 0


def test_no_countdown_waits_for_a_decision(live: LiveService, clock: FakeClock) -> None:
    sid = live.create(spec(countdown_s=None)).id
    assert live.proposal(sid).deadline is None
    clock.advance(3600)
    assert live.expire_due() == 0
    assert live.proposal(sid).step == 0


def test_pause_resume_end(live: LiveService, clock: FakeClock) -> None:
    sid = live.create(spec()).id
    p = live.proposal(sid)
    assert live.pause(sid).status == "paused"
    assert live.pause(sid).status == "paused"  # idempotent
    with pytest.raises(Conflict, match="paused"):
        live.proposal(sid)
    with pytest.raises(Conflict, match="paused"):
        live.decide(sid, p.proposal_id, None)
    clock.advance(100)
    assert live.expire_due() == 0  # no countdown while paused
    assert live.resume(sid).status == "running"
    resumed = live.proposal(sid)
    assert resumed.proposal_id == p.proposal_id and resumed.deadline.timestamp() == pytest.approx(
        clock.now() + 3.0
    )
    assert live.end(sid).status == "ended"
    assert live.end(sid).status == "ended"
    for action in (live.pause, live.resume):
        with pytest.raises(Conflict, match="ended"):
            action(sid)
    with pytest.raises(Conflict, match="ended"):
        live.proposal(sid)
    assert live.store.get_session(sid).ended_at is not None


def test_bad_requests(live: LiveService) -> None:
    sid = live.create(spec()).id
    p = live.proposal(sid)
    with pytest.raises(InvalidRequest, match="unknown action"):
        live.decide(sid, p.proposal_id, "dance")
    with pytest.raises(Conflict, match="not pending"):
        live.decide(sid, "nope", None)
    with pytest.raises(Conflict, match="not pending"):
        live.decide(sid, f"{sid}:5", None)
    with pytest.raises(SessionNotFound):
        live.decide("missing", "x", None)
    with pytest.raises(SessionNotFound):
        live.proposal("missing")
    with pytest.raises(InvalidRequest, match="learner"):
        live.create(spec(learner_config={"no_such_knob": 1}))
    assert live.get(sid).step_count == 0


def test_first_decision_wins_under_concurrency(live: LiveService) -> None:
    sid = live.create(spec()).id
    p = live.proposal(sid)
    results: list[object] = []
    barrier = threading.Barrier(3)

    def decide(action: str) -> None:
        barrier.wait()
        try:
            results.append(live.decide(sid, p.proposal_id, action).step.executed_action)
        except Conflict as exc:
            results.append(exc)

    threads = [threading.Thread(target=decide, args=(a,)) for a in ("encouragement", "waving", "proposition")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sum(isinstance(r, Action) for r in results) == 1
    assert sum(isinstance(r, Conflict) for r in results) == 2
    assert live.get(sid).step_count == 1


def test_events_follow_the_commit_in_order(live: LiveService) -> None:
    sid = live.create(spec()).id

    async def follow() -> list[tuple[int, str, int]]:
        sub = live.broker.subscribe(sid)
        seen: list[tuple[int, str, int]] = []
        p = live.proposal(sid)
        await asyncio.to_thread(live.decide, sid, p.proposal_id, None)
        for _ in range(2):
            event = await asyncio.wait_for(sub.get(), 5)
            # When the event arrives the step is already in the database.
            seen.append((event.seq, event.kind, live.store.get_session(sid).step_count))
        sub.close()
        return seen

    seen = asyncio.run(follow())
    assert [kind for _seq, kind, _count in seen] == ["step", "proposal"]
    assert all(count == 1 for *_rest, count in seen)
    assert seen[1][0] == seen[0][0] + 1


def test_snapshot_has_the_pending_proposal_and_history(live: LiveService) -> None:
    sid = live.create(spec()).id
    for _ in range(3):
        live.decide(sid, live.proposal(sid).proposal_id, None)
    snap = live.snapshot(sid)
    assert snap.proposal is not None and snap.proposal.step == 3
    assert [s.step for s in snap.history] == [0, 1, 2]
    assert snap.history[-1].proposed_counts[snap.history[-1].proposed_action] >= 1
    assert snap.seq > 0


def test_resume_after_restart(make_live: Callable[..., LiveService], clock: FakeClock) -> None:
    first = make_live()
    sid = first.create(spec(learner="paper")).id
    for i in range(5):
        p = first.proposal(sid)
        first.decide(sid, p.proposal_id, None if i % 2 else OTHER[p.action])
    pending = first.proposal(sid)
    first.stop()

    second = make_live()
    again = second.proposal(sid)
    assert again.proposal_id == pending.proposal_id and again.action == pending.action
    assert again.deadline == pending.deadline  # kept exactly across the restart
    assert again.scores == pytest.approx(pending.scores)
    assert len(second.snapshot(sid).history) == 5
    # An identical repeat of a decision taken before the restart is still recognised.
    assert second.decide(sid, f"{sid}:0", OTHER[second.history(sid)[0].proposed_action]).step.step == 0
    out = second.decide(sid, again.proposal_id, None)
    assert out.step.step == 5 and second.get(sid).step_count == 6


def test_a_deadline_that_passed_during_a_restart_gets_a_fresh_countdown(
    make_live: Callable[..., LiveService], clock: FakeClock
) -> None:
    first = make_live()
    sid = first.create(spec()).id
    pending = first.proposal(sid)
    first.stop()
    clock.advance(60)
    second = make_live()
    again = second.proposal(sid)
    assert again.proposal_id == pending.proposal_id
    assert again.deadline.timestamp() == pytest.approx(clock.now() + 3.0)
    assert second.get(sid).step_count == 0


def test_paused_sessions_stay_paused_after_restart(make_live: Callable[..., LiveService]) -> None:
    first = make_live()
    sid = first.create(spec()).id
    first.pause(sid)
    first.stop()
    second = make_live()
    assert second.get(sid).status == "paused"
    second.resume(sid)
    assert second.proposal(sid).proposal_id == f"{sid}:0"


def test_the_timer_runs_time_outs_on_the_wall_clock(make_live: Callable[..., LiveService]) -> None:
    live = make_live(clock_=SystemClock(), start=True)
    sid = live.create(spec(countdown_s=0.5)).id
    deadline = time.monotonic() + 5
    while live.store.get_session(sid).step_count < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    rows = live.store.steps(sid)
    assert len(rows) >= 2 and all(r.decision == "timed_out" for r in rows)


def test_start_reloads_running_sessions(make_live: Callable[..., LiveService], clock: FakeClock) -> None:
    first = make_live()
    sid = first.create(spec()).id
    first.stop()
    second = make_live(start=True)
    deadline = time.monotonic() + 5
    while second.registry.get(sid) is None and time.monotonic() < deadline:  # loaded in the background
        time.sleep(0.01)
    clock.advance(3.5)
    while second.store.get_session(sid).step_count < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert second.store.get_session(sid).step_count == 1


def test_pending_after_a_decision_is_committed_with_the_step(
    make_live: Callable[..., LiveService], clock: FakeClock
) -> None:
    first = make_live(start=True)
    sid = first.create(spec()).id
    out = first.decide(sid, f"{sid}:0", None)
    assert out.next_proposal is not None
    deadline = time.monotonic() + 5
    while first.store.get_session(sid).pending_proposal_id != f"{sid}:1" and time.monotonic() < deadline:
        time.sleep(0.01)
    assert first.store.get_session(sid).pending_proposal_id == f"{sid}:1"
    first.decide(sid, f"{sid}:1", None)
    first.stop()  # flushes what is queued
    stored = first.store.get_session(sid)
    assert stored.pending_proposal_id == f"{sid}:2" and stored.step_count == 2
    second = make_live()
    again = second.proposal(sid)
    assert again.proposal_id == f"{sid}:2"
    assert again.deadline == first.snapshot(sid).proposal.deadline  # type: ignore[union-attr]


def test_a_decision_is_one_commit_that_carries_the_next_deadline(
    make_live: Callable[..., LiveService], clock: FakeClock
) -> None:
    from sqlalchemy import event

    live = make_live(start=True)
    sid = live.create(spec()).id
    commits: list[object] = []

    def count(conn: object) -> None:
        commits.append(conn)

    event.listen(live.store.db.engine, "commit", count)
    try:
        out = live.decide(sid, f"{sid}:0", None)
    finally:
        event.remove(live.store.db.engine, "commit", count)
    assert len(commits) == 1
    nxt = out.next_proposal
    assert nxt is not None and nxt.deadline.timestamp() == pytest.approx(clock.now() + 3.0)
    # Right after the answer (no writer thread, no flush), the row has the next proposal.
    stored = live.store.get_session(sid)
    assert stored.pending is not None and stored.pending.proposal_id == nxt.proposal_id
    assert stored.pending.step == 1 and stored.pending.deadline == nxt.deadline


def test_after_a_crash_the_pending_deadline_is_on_the_session_row(
    make_live: Callable[..., LiveService], clock: FakeClock
) -> None:
    first = make_live(start=True)
    sid = first.create(spec()).id
    first.decide(sid, f"{sid}:0", None)
    out = first.decide(sid, f"{sid}:1", "waving")
    assert out.next_proposal is not None and out.next_proposal.deadline is not None
    # No stop(): a crash. A second process on the same file finds the proposal and its deadline.
    clock.advance(1.0)
    second = make_live()
    again = second.proposal(sid)
    assert again.proposal_id == f"{sid}:2"
    assert again.deadline == out.next_proposal.deadline


def test_a_failed_commit_shows_nothing(make_live: Callable[..., LiveService]) -> None:
    from app.store import StoreError

    live = make_live()
    sid = live.create(spec()).id
    seen: list[object] = []
    live.broker.publish = seen.append  # type: ignore[method-assign]

    def broken(*_a: object, **_k: object) -> None:
        raise StoreError("disk full")

    real = live.store.append_step
    live.store.append_step = broken  # type: ignore[method-assign]
    with pytest.raises(StoreError):
        live.decide(sid, f"{sid}:0", None)
    assert seen == []
    live.store.append_step = real  # type: ignore[method-assign]
    assert live.proposal(sid).proposal_id == f"{sid}:0"  # rebuilt from the log
    assert live.store.get_session(sid).step_count == 0


@pytest.mark.slow
def test_many_sessions_deciding_and_timing_out_at_once(make_live: Callable[..., LiveService]) -> None:
    import random

    live = make_live(clock_=SystemClock(), start=True)
    sids = [live.create(spec(name=f"s{i}", seed=i, countdown_s=0.5)).id for i in range(20)]
    errors: list[BaseException] = []
    decided = {sid: 0 for sid in sids}

    def supervise(sid: str, rng: random.Random) -> None:
        try:
            for _ in range(15):
                time.sleep(rng.uniform(0, 0.6))  # sometimes too late: the proposal runs
                try:
                    p = live.proposal(sid)
                    live.decide(sid, p.proposal_id, rng.choice([None, "encouragement", "waving"]))
                    decided[sid] += 1
                except Conflict:
                    pass
        except BaseException as exc:  # surfaced below
            errors.append(exc)

    threads = [threading.Thread(target=supervise, args=(sid, random.Random(i))) for i, sid in enumerate(sids)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for sid in sids:
        live.pause(sid)  # the countdowns stop: the counts hold still
        rows = live.store.steps(sid)
        assert [r.step for r in rows] == list(range(len(rows)))
        assert sum(r.decision != "timed_out" for r in rows) == decided[sid]
        info = live.get(sid)
        assert info.pending is not None
        assert info.step_count == len(rows) and info.pending.step == len(rows)
    assert any(r.decision == "timed_out" for sid in sids for r in live.store.steps(sid))
