"""The live rules without HTTP: countdown, decisions, time-outs, pause/resume/end, restart."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable

import pytest

from app.live.clock import FakeClock, SystemClock
from app.live.errors import Conflict, InvalidRequest
from app.live.manager import LiveManager
from app.store import SessionNotFound
from tests.live.conftest import spec

OTHER = {"encouragement": "waving", "waving": "proposition", "proposition": "encouragement"}


def test_create_makes_a_proposal_with_a_server_deadline(manager: LiveManager, clock: FakeClock) -> None:
    info = manager.create(spec())
    p = manager.proposal(info.id)
    assert p.proposal_id == f"{info.id}:0" and p.step == 0
    assert p.proposed_at == clock.now() and p.deadline == pytest.approx(clock.now() + 3.0)
    assert set(p.scores) == {"encouragement", "waving", "proposition"}
    assert manager.get(info.id).pending_proposal_id == p.proposal_id
    assert manager.store.get_session(info.id).pending_proposal_id == p.proposal_id


def test_accept_and_override(manager: LiveManager) -> None:
    sid = manager.create(spec()).id
    p0 = manager.proposal(sid)
    accepted = manager.decide(sid, p0.proposal_id, None)
    assert accepted.step.decision == "accepted" and not accepted.step.intervened
    assert accepted.step.executed_action == p0.action
    assert accepted.next_proposal is not None and accepted.next_proposal.step == 1
    p1 = accepted.next_proposal
    overridden = manager.decide(sid, p1.proposal_id, OTHER[p1.action])
    assert overridden.step.decision == "overridden" and overridden.step.intervened
    assert overridden.step.executed_action == OTHER[p1.action]
    info = manager.get(sid)
    assert (info.step_count, info.interventions) == (2, 1)
    assert [r.decision for r in manager.store.steps(sid)] == ["accepted", "overridden"]


def test_explicit_proposed_action_is_an_acceptance(manager: LiveManager) -> None:
    sid = manager.create(spec()).id
    p = manager.proposal(sid)
    assert manager.decide(sid, p.proposal_id, p.action).step.decision == "accepted"


def test_identical_repeat_returns_the_same_outcome(manager: LiveManager) -> None:
    sid = manager.create(spec()).id
    p = manager.proposal(sid)
    first = manager.decide(sid, p.proposal_id, OTHER[p.action])
    assert manager.decide(sid, p.proposal_id, OTHER[p.action]) is first
    assert manager.get(sid).step_count == 1


def test_accept_repeated_as_explicit_action_is_identical(manager: LiveManager) -> None:
    sid = manager.create(spec()).id
    p = manager.proposal(sid)
    first = manager.decide(sid, p.proposal_id, None)
    assert manager.decide(sid, p.proposal_id, p.action) is first


def test_a_different_decision_on_a_decided_proposal_conflicts(manager: LiveManager) -> None:
    sid = manager.create(spec()).id
    p = manager.proposal(sid)
    manager.decide(sid, p.proposal_id, None)
    with pytest.raises(Conflict, match="already decided.*accepted"):
        manager.decide(sid, p.proposal_id, OTHER[p.action])
    assert manager.get(sid).step_count == 1


def test_the_deadline_runs_the_proposal(manager: LiveManager, clock: FakeClock) -> None:
    sid = manager.create(spec()).id
    p = manager.proposal(sid)
    clock.advance(2.9)
    assert manager.proposal(sid).proposal_id == p.proposal_id
    clock.advance(0.2)
    nxt = manager.proposal(sid)
    assert nxt.step == 1 and nxt.deadline == pytest.approx(clock.now() + 3.0)
    row = manager.store.steps(sid)[0]
    assert row.decision == "timed_out" and not row.intervened and row.proposal_id == p.proposal_id
    with pytest.raises(Conflict, match="timed out.*passive acceptance"):
        manager.decide(sid, p.proposal_id, None)


def test_a_late_decision_loses_to_the_deadline(manager: LiveManager, clock: FakeClock) -> None:
    sid = manager.create(spec()).id
    p = manager.proposal(sid)
    clock.advance(3.0)  # the timer has not run yet: the decision itself applies the time-out first
    with pytest.raises(Conflict, match="timed out"):
        manager.decide(sid, p.proposal_id, OTHER[p.action])
    assert manager.store.steps(sid)[0].decision == "timed_out"


def test_expire_due_applies_every_due_time_out(manager: LiveManager, clock: FakeClock) -> None:
    a = manager.create(spec(name="a")).id
    b = manager.create(spec(name="b", countdown_s=10.0)).id
    clock.advance(3.5)
    assert manager.expire_due() == 1
    assert manager.store.get_session(a).step_count == 1
    assert manager.store.get_session(b).step_count == 0


def test_no_countdown_waits_for_a_decision(manager: LiveManager, clock: FakeClock) -> None:
    sid = manager.create(spec(countdown_s=None)).id
    assert manager.proposal(sid).deadline is None
    clock.advance(3600)
    assert manager.expire_due() == 0
    assert manager.proposal(sid).step == 0


def test_pause_resume_end(manager: LiveManager, clock: FakeClock) -> None:
    sid = manager.create(spec()).id
    p = manager.proposal(sid)
    assert manager.pause(sid).status == "paused"
    assert manager.pause(sid).status == "paused"  # idempotent
    with pytest.raises(Conflict, match="paused"):
        manager.proposal(sid)
    with pytest.raises(Conflict, match="paused"):
        manager.decide(sid, p.proposal_id, None)
    clock.advance(100)
    assert manager.expire_due() == 0  # no countdown while paused
    assert manager.resume(sid).status == "running"
    resumed = manager.proposal(sid)
    assert resumed.proposal_id == p.proposal_id and resumed.deadline == pytest.approx(clock.now() + 3.0)
    assert manager.end(sid).status == "ended"
    assert manager.end(sid).status == "ended"
    for action in (manager.pause, manager.resume):
        with pytest.raises(Conflict, match="ended"):
            action(sid)
    with pytest.raises(Conflict, match="ended"):
        manager.proposal(sid)
    assert manager.store.get_session(sid).ended_at is not None


def test_bad_requests(manager: LiveManager) -> None:
    sid = manager.create(spec()).id
    p = manager.proposal(sid)
    with pytest.raises(InvalidRequest, match="unknown action"):
        manager.decide(sid, p.proposal_id, "dance")
    with pytest.raises(Conflict, match="not pending"):
        manager.decide(sid, "nope", None)
    with pytest.raises(Conflict, match="not pending"):
        manager.decide(sid, f"{sid}:5", None)
    with pytest.raises(SessionNotFound):
        manager.decide("missing", "x", None)
    with pytest.raises(SessionNotFound):
        manager.proposal("missing")
    with pytest.raises(InvalidRequest, match="learner"):
        manager.create(spec(learner="nope"))
    assert manager.get(sid).step_count == 0


def test_first_decision_wins_under_concurrency(manager: LiveManager) -> None:
    sid = manager.create(spec()).id
    p = manager.proposal(sid)
    results: list[object] = []
    barrier = threading.Barrier(3)

    def decide(action: str) -> None:
        barrier.wait()
        try:
            results.append(manager.decide(sid, p.proposal_id, action).step.executed_action)
        except Conflict as exc:
            results.append(exc)

    threads = [threading.Thread(target=decide, args=(a,)) for a in ("encouragement", "waving", "proposition")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sum(isinstance(r, str) for r in results) == 1
    assert sum(isinstance(r, Conflict) for r in results) == 2
    assert manager.get(sid).step_count == 1


def test_events_follow_the_commit_in_order(manager: LiveManager) -> None:
    sid = manager.create(spec()).id

    async def follow() -> list[tuple[int, str, int]]:
        sub = manager.broker.subscribe(sid)
        seen: list[tuple[int, str, int]] = []
        p = manager.proposal(sid)
        await asyncio.to_thread(manager.decide, sid, p.proposal_id, None)
        for _ in range(2):
            event = await asyncio.wait_for(sub.get(), 5)
            # When the event arrives the step is already in the database.
            seen.append((event.seq, event.kind, manager.store.get_session(sid).step_count))
        sub.close()
        return seen

    seen = asyncio.run(follow())
    assert [kind for _seq, kind, _count in seen] == ["step", "proposal"]
    assert all(count == 1 for *_rest, count in seen)
    assert seen[1][0] == seen[0][0] + 1


def test_snapshot_has_the_pending_proposal_and_history(manager: LiveManager) -> None:
    sid = manager.create(spec()).id
    for _ in range(3):
        manager.decide(sid, manager.proposal(sid).proposal_id, None)
    snap = manager.snapshot(sid)
    assert snap.proposal is not None and snap.proposal.step == 3
    assert [s.step for s in snap.history] == [0, 1, 2]
    assert snap.history[-1].proposed_counts[snap.history[-1].proposed_action] >= 1
    assert snap.seq > 0


def test_resume_after_restart(make_manager: Callable[..., LiveManager], clock: FakeClock) -> None:
    first = make_manager()
    sid = first.create(spec(learner="paper")).id
    for i in range(5):
        p = first.proposal(sid)
        first.decide(sid, p.proposal_id, None if i % 2 else OTHER[p.action])
    pending = first.proposal(sid)
    first.stop()

    second = make_manager()
    again = second.proposal(sid)
    assert again.proposal_id == pending.proposal_id and again.action == pending.action
    assert again.deadline == pytest.approx(pending.deadline)
    assert again.scores == pytest.approx(pending.scores)
    assert len(second.snapshot(sid).history) == 5
    # An identical repeat of a decision taken before the restart is still recognised.
    assert second.decide(sid, f"{sid}:0", OTHER[second.history(sid)[0].proposed_action]).step.step == 0
    out = second.decide(sid, again.proposal_id, None)
    assert out.step.step == 5 and second.get(sid).step_count == 6


def test_a_deadline_that_passed_during_a_restart_gets_a_fresh_countdown(
    make_manager: Callable[..., LiveManager], clock: FakeClock
) -> None:
    first = make_manager()
    sid = first.create(spec()).id
    pending = first.proposal(sid)
    first.stop()
    clock.advance(60)
    second = make_manager()
    again = second.proposal(sid)
    assert again.proposal_id == pending.proposal_id
    assert again.deadline == pytest.approx(clock.now() + 3.0)
    assert second.get(sid).step_count == 0


def test_paused_sessions_stay_paused_after_restart(make_manager: Callable[..., LiveManager]) -> None:
    first = make_manager()
    sid = first.create(spec()).id
    first.pause(sid)
    first.stop()
    second = make_manager()
    assert second.get(sid).status == "paused"
    second.resume(sid)
    assert second.proposal(sid).proposal_id == f"{sid}:0"


def test_the_timer_runs_time_outs_on_the_wall_clock(make_manager: Callable[..., LiveManager]) -> None:
    manager = make_manager(clock_=SystemClock(), start=True)
    sid = manager.create(spec(countdown_s=0.5)).id
    deadline = time.monotonic() + 5
    while manager.store.get_session(sid).step_count < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    rows = manager.store.steps(sid)
    assert len(rows) >= 2 and all(r.decision == "timed_out" for r in rows)


def test_start_reloads_running_sessions(make_manager: Callable[..., LiveManager], clock: FakeClock) -> None:
    first = make_manager()
    sid = first.create(spec()).id
    first.stop()
    second = make_manager(start=True)
    deadline = time.monotonic() + 5
    while sid not in second._sessions and time.monotonic() < deadline:  # loaded in the background
        time.sleep(0.01)
    clock.advance(3.5)
    while second.store.get_session(sid).step_count < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert second.store.get_session(sid).step_count == 1


def test_pending_after_a_decision_is_committed_with_the_step(
    make_manager: Callable[..., LiveManager], clock: FakeClock
) -> None:
    first = make_manager(start=True)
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
    second = make_manager()
    again = second.proposal(sid)
    assert again.proposal_id == f"{sid}:2"
    assert again.deadline == pytest.approx(first.snapshot(sid).proposal.deadline)  # type: ignore[union-attr]


def test_a_decision_is_one_commit_that_carries_the_next_deadline(
    make_manager: Callable[..., LiveManager], clock: FakeClock
) -> None:
    from sqlalchemy import event

    manager = make_manager(start=True)
    sid = manager.create(spec()).id
    commits: list[object] = []

    def count(conn: object) -> None:
        commits.append(conn)

    event.listen(manager.store.db.engine, "commit", count)
    try:
        out = manager.decide(sid, f"{sid}:0", None)
    finally:
        event.remove(manager.store.db.engine, "commit", count)
    assert len(commits) == 1
    nxt = out.next_proposal
    assert nxt is not None and nxt.deadline == pytest.approx(clock.now() + 3.0)
    # Right after the answer (no writer thread, no flush), the row has the next proposal.
    stored = manager.store.get_session(sid)
    assert stored.pending_proposal_id == nxt.proposal_id and stored.pending_step == 1
    assert stored.pending_deadline is not None
    assert stored.pending_deadline.timestamp() == pytest.approx(nxt.deadline)


def test_after_a_crash_the_pending_deadline_is_on_the_session_row(
    make_manager: Callable[..., LiveManager], clock: FakeClock
) -> None:
    first = make_manager(start=True)
    sid = first.create(spec()).id
    first.decide(sid, f"{sid}:0", None)
    out = first.decide(sid, f"{sid}:1", "waving")
    assert out.next_proposal is not None and out.next_proposal.deadline is not None
    # No stop(): a crash. A second process on the same file finds the proposal and its deadline.
    clock.advance(1.0)
    second = make_manager()
    again = second.proposal(sid)
    assert again.proposal_id == f"{sid}:2"
    assert again.deadline == pytest.approx(out.next_proposal.deadline)


def test_a_failed_commit_shows_nothing(make_manager: Callable[..., LiveManager]) -> None:
    from app.store import StoreError

    manager = make_manager()
    sid = manager.create(spec()).id
    seen: list[object] = []
    manager.broker.publish = seen.append  # type: ignore[method-assign]

    def broken(*_a: object, **_k: object) -> None:
        raise StoreError("disk full")

    real = manager.store.append_step
    manager.store.append_step = broken  # type: ignore[method-assign]
    with pytest.raises(StoreError):
        manager.decide(sid, f"{sid}:0", None)
    assert seen == []
    manager.store.append_step = real  # type: ignore[method-assign]
    assert manager.proposal(sid).proposal_id == f"{sid}:0"  # rebuilt from the log
    assert manager.store.get_session(sid).step_count == 0


@pytest.mark.slow
def test_many_sessions_deciding_and_timing_out_at_once(make_manager: Callable[..., LiveManager]) -> None:
    import random

    manager = make_manager(clock_=SystemClock(), start=True)
    sids = [manager.create(spec(name=f"s{i}", seed=i, countdown_s=0.5)).id for i in range(20)]
    errors: list[BaseException] = []
    decided = {sid: 0 for sid in sids}

    def supervise(sid: str, rng: random.Random) -> None:
        try:
            for _ in range(15):
                time.sleep(rng.uniform(0, 0.6))  # sometimes too late: the proposal runs
                try:
                    p = manager.proposal(sid)
                    manager.decide(sid, p.proposal_id, rng.choice([None, "encouragement", "waving"]))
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
        manager.pause(sid)  # the countdowns stop: the counts hold still
        rows = manager.store.steps(sid)
        assert [r.step for r in rows] == list(range(len(rows)))
        assert sum(r.decision != "timed_out" for r in rows) == decided[sid]
        info = manager.get(sid)
        assert info.step_count == len(rows) and info.pending_step == len(rows)
    assert any(r.decision == "timed_out" for sid in sids for r in manager.store.steps(sid))
