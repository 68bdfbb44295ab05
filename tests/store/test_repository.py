"""The store: sessions and steps round-trip exactly, counters and pending proposals move together."""

from __future__ import annotations

import threading
from dataclasses import replace
from datetime import UTC, datetime, timedelta

import pytest

from app.domain import Action, DecisionKind, InvalidSpec, SessionSpec
from app.engine import StepRecord, run
from app.learner import make_learner
from app.sim import ChildEnv
from app.store import SessionNotFound, Store, StoreError
from app.store.repository import Pending
from app.supervisor import ScriptedSupervisor


def records(n: int = 30, seed: int = 1, learner: str = "random") -> list[StepRecord]:
    """A short supervised run (random proposals: plenty of interventions)."""
    return run(ChildEnv("high"), make_learner(learner, seed=seed), ScriptedSupervisor(0.6, 0.6), n, seed)


def test_create_and_get_session(store: Store) -> None:
    spec = SessionSpec(
        name="Alice",
        profile="asymmetric",
        learner="random",
        seed=7,
        countdown_s=None,
        learner_config={},
        supervisor_kind="api",
    )
    info = store.create_session(spec)
    assert info.spec == spec
    assert (spec.motivation_threshold, spec.engagement_threshold) == (0.9, 0.6)
    assert info.status == "running" and info.step_count == 0 and info.interventions == 0
    assert info.created_at.tzinfo is not None and info.created_at.utcoffset() == timedelta(0)
    again = store.get_session(info.id)
    assert again == info


def test_custom_profile_keeps_its_thresholds(store: Store) -> None:
    spec = SessionSpec(name="c", profile="custom", motivation_threshold=0.25, engagement_threshold=0.75)
    assert store.get_session(store.create_session(spec).id).spec == spec


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"profile": "medium"}, "unknown child profile"),
        ({"profile": "custom"}, "motivation_threshold"),
        ({"motivation_threshold": 1.5}, "motivation_threshold"),
        ({"learner": "oracle"}, "unknown learner"),
        ({"seed": -1}, "seed"),
        ({"countdown_s": 0}, "countdown_s"),
        ({"condition": "chaotic"}, "unknown condition"),
        ({"supervisor_kind": "robot"}, "supervisor kind"),
        ({"name": ""}, "name"),
    ],
)
def test_bad_specs_are_refused(store: Store, changes: dict, message: str) -> None:
    with pytest.raises(InvalidSpec, match=message):  # unknown names: already on construction
        store.create_session(SessionSpec(**{"name": "x", **changes}))
    assert store.list_sessions() == []


def test_unknown_session(store: Store) -> None:
    with pytest.raises(SessionNotFound, match="no session with id 'nope'"):
        store.get_session("nope")
    with pytest.raises(SessionNotFound):
        store.steps("nope")
    with pytest.raises(SessionNotFound):
        store.append_step("nope", records(1)[0])


def test_steps_round_trip_exactly(store: Store) -> None:
    info = store.create_session(SessionSpec(name="r", learner="random"))
    t0 = datetime(2026, 1, 2, 3, 4, 5, 678901, tzinfo=UTC)
    logged = [
        replace(
            record,
            proposal_id=f"p{i}",
            proposed_at=t0 + timedelta(seconds=i),
            deadline=t0 + timedelta(seconds=i + 3),
            decided_at=t0 + timedelta(seconds=i, milliseconds=900),
        )
        for i, record in enumerate(records(30))
    ]
    for record in logged:
        info = store.append_step(info.id, record)
    # The record read back is the record written: every field, the running counts included.
    assert store.steps(info.id) == logged
    assert info.step_count == 30
    assert info.interventions == sum(r.intervened for r in logged) == logged[-1].interventions > 0
    rows = store.steps(info.id)
    assert rows[5].proposed_at == t0 + timedelta(seconds=5)
    assert rows[5].decided_at is not None and rows[5].decided_at.tzinfo is not None
    assert isinstance(rows[5].proposed_action, Action) and isinstance(rows[5].decision, DecisionKind)
    assert store.steps(info.id, start=28) == logged[28:]  # the running counts start from step 0


def test_append_steps_batch(store: Store) -> None:
    info = store.create_session(SessionSpec(name="b", learner="random", supervisor_kind="script"))
    logged = records(50)
    info = store.append_steps(info.id, logged[:20])
    info = store.append_steps(info.id, logged[20:])
    assert info.step_count == 50
    assert store.steps(info.id) == logged


def test_steps_must_come_in_order(store: Store) -> None:
    info = store.create_session(SessionSpec(name="o", learner="random"))
    logged = records(3)
    store.append_step(info.id, logged[0])
    with pytest.raises(StoreError, match="next one is step 1"):
        store.append_step(info.id, logged[0])
    with pytest.raises(StoreError, match="next one is step 1"):
        store.append_steps(info.id, logged[2:])
    assert store.get_session(info.id).step_count == 1
    assert len(store.steps(info.id)) == 1


def test_pending_proposal_is_cleared_by_the_step(store: Store) -> None:
    info = store.create_session(SessionSpec(name="p", learner="random"))
    now = datetime.now(UTC)
    stored = store.set_pending(info.id, Pending("abc", 0, now, now + timedelta(seconds=3)))
    assert stored == store.get_session(info.id)
    assert stored.pending == Pending("abc", 0, now, now + timedelta(seconds=3))
    assert stored.pending_proposal_id == "abc"
    after = store.append_step(info.id, replace(records(1)[0], proposal_id="abc", proposed_at=now))
    assert after.pending is None and after.pending_proposal_id is None
    with pytest.raises(StoreError, match="next one is step 1"):
        store.set_pending(info.id, Pending("x", 0, now, None))


def test_step_and_next_pending_commit_together(store: Store) -> None:
    info = store.create_session(SessionSpec(name="p", learner="random"))
    now = datetime.now(UTC)
    nxt = Pending(proposal_id="p:1", step=1, proposed_at=now, deadline=now + timedelta(seconds=3))
    first = replace(records(1)[0], proposal_id="p:0", proposed_at=now)
    after = store.append_step(info.id, first, next_pending=nxt)
    stored = store.get_session(info.id)
    assert after == stored
    assert (stored.step_count, stored.pending) == (1, nxt)
    without = Pending(proposal_id="p:2", step=2, proposed_at=now, deadline=None)
    after = store.append_step(info.id, records(2)[1], next_pending=without)
    assert after.pending == without == store.get_session(info.id).pending


def test_next_pending_for_the_wrong_step_changes_nothing(store: Store) -> None:
    info = store.create_session(SessionSpec(name="p", learner="random"))
    now = datetime.now(UTC)
    wrong = Pending(proposal_id="p:5", step=5, proposed_at=now, deadline=None)
    with pytest.raises(StoreError, match="for step 1, not step 5"):
        store.append_step(info.id, records(1)[0], next_pending=wrong)
    assert store.get_session(info.id) == info and store.steps(info.id) == []


def test_one_decision_is_one_transaction(store: Store) -> None:
    from sqlalchemy import event

    info = store.create_session(SessionSpec(name="p", learner="random"))
    now = datetime.now(UTC)
    commits: list[object] = []

    def count(conn: object) -> None:
        commits.append(conn)

    event.listen(store.db.engine, "commit", count)
    try:
        nxt = Pending(proposal_id="p:1", step=1, proposed_at=now, deadline=now)
        store.append_step(info.id, records(1)[0], next_pending=nxt)
    finally:
        event.remove(store.db.engine, "commit", count)
    assert len(commits) == 1


def test_pausing_stores_the_proposal_without_its_deadline_in_the_same_transaction(store: Store) -> None:
    info = store.create_session(SessionSpec(name="p", learner="random"))
    now = datetime.now(UTC)
    store.set_pending(info.id, Pending("p:0", 0, now, now + timedelta(seconds=3)))
    paused = store.set_status(info.id, "paused", pending=Pending("p:0", 0, now, None))
    assert paused.status == "paused" and paused.pending == Pending("p:0", 0, now, None)
    ended = store.set_status(info.id, "ended", pending=Pending("p:0", 0, now, None))
    assert ended.pending is None  # nothing is pending in an ended session


def test_status_and_ended_at(store: Store) -> None:
    info = store.create_session(SessionSpec(name="s", learner="random"))
    assert store.set_status(info.id, "paused").status == "paused"
    assert store.set_status(info.id, "running").status == "running"
    ended = store.set_status(info.id, "ended")
    assert ended.status == "ended" and ended.ended_at is not None
    with pytest.raises(StoreError, match="has ended"):
        store.set_status(info.id, "running")
    with pytest.raises(StoreError, match="has ended"):
        store.append_step(info.id, records(1)[0])
    with pytest.raises(StoreError, match="unknown status"):
        store.set_status(info.id, "sleeping")


def test_list_sessions_filters(store: Store) -> None:
    t = datetime(2026, 5, 1, tzinfo=UTC)
    a = store.create_session(SessionSpec(name="a", profile="high", learner="random"), created_at=t)
    b = store.create_session(
        SessionSpec(name="b", profile="low", learner="paper"), created_at=t + timedelta(days=1)
    )
    c = store.create_session(
        SessionSpec(name="c", profile="low", learner="random", condition="unsupervised"),
        created_at=t + timedelta(days=2),
    )
    store.set_status(c.id, "ended")

    def ids(**kw: object) -> list[str]:
        return [s.id for s in store.list_sessions(**kw)]  # type: ignore[arg-type]

    assert ids() == [a.id, b.id, c.id]
    assert ids(profile="low") == [b.id, c.id]
    assert ids(learner="random") == [a.id, c.id]
    assert ids(condition="unsupervised") == [c.id]
    assert ids(since=t + timedelta(hours=12)) == [b.id, c.id]
    assert ids(until=t + timedelta(hours=12)) == [a.id]
    assert ids(status="ended") == [c.id]
    assert ids(profile=["high", "low"], learner="paper") == [b.id]
    with pytest.raises(StoreError, match="aware"):
        store.list_sessions(since=datetime(2026, 1, 1))


def test_concurrent_writers_from_threads(store: Store) -> None:
    sessions = [store.create_session(SessionSpec(name=f"t{i}", learner="random")) for i in range(4)]
    logs = {s.id: records(25, seed=i) for i, s in enumerate(sessions)}
    errors: list[BaseException] = []

    def work(session_id: str) -> None:
        try:
            for record in logs[session_id]:
                store.append_step(session_id, record)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(s.id,)) for s in sessions]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    for s in sessions:
        assert store.steps(s.id) == logs[s.id]
        assert store.get_session(s.id).step_count == 25


def test_delete_session_removes_its_steps(store: Store) -> None:
    info = store.create_session(SessionSpec(name="d", learner="random"))
    store.append_steps(info.id, records(5))
    store.save_checkpoint(info.id, 0, b"x")
    store.delete_session(info.id)
    with pytest.raises(SessionNotFound):
        store.get_session(info.id)


def test_steps_of_concurrent_sessions_share_commits(store: Store) -> None:
    import time

    from sqlalchemy import event

    sessions = [store.create_session(SessionSpec(name=f"g{i}", learner="random", seed=i)) for i in range(8)]
    logs = {info.id: records(10, seed=i) for i, info in enumerate(sessions)}
    commits: list[object] = []

    def slow_commit(conn: object) -> None:  # a slow disk: the others queue up meanwhile
        commits.append(conn)
        time.sleep(0.005)

    event.listen(store.db.engine, "commit", slow_commit)
    errors: list[BaseException] = []

    def supervise(sid: str) -> None:
        try:
            for record in logs[sid]:
                info = store.append_step(sid, record)
                assert info.step_count == record.step + 1  # answered only once committed
        except BaseException as exc:
            errors.append(exc)

    try:
        threads = [threading.Thread(target=supervise, args=(sid,)) for sid in logs]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        event.remove(store.db.engine, "commit", slow_commit)
    assert errors == []
    for sid, log in logs.items():
        assert store.steps(sid) == log
        assert store.get_session(sid).step_count == 10
    assert len(commits) < 80  # steps that arrived while a commit ran shared the next one


def test_a_refused_step_in_a_group_fails_alone_and_the_others_commit(store: Store) -> None:
    import time

    from sqlalchemy import event

    a = store.create_session(SessionSpec(name="a", learner="random"))
    b = store.create_session(SessionSpec(name="b", learner="random"))
    log = records(2)

    begun = threading.Event()

    def slow_commit(conn: object) -> None:  # a slow disk: what comes meanwhile queues up
        begun.set()
        time.sleep(0.05)

    event.listen(store.db.engine, "commit", slow_commit)
    try:
        blocker = threading.Thread(target=store.append_step, args=(a.id, log[0]))
        blocker.start()
        assert begun.wait(10)  # the writer is now committing a's step; the next two queue up together
        results: dict[str, object] = {}

        def call(name: str, fn: object, *args: object) -> None:
            try:
                results[name] = fn(*args)  # type: ignore[operator]
            except Exception as exc:
                results[name] = exc

        threads = [
            threading.Thread(target=call, args=("wrong step", store.append_step, b.id, log[1])),
            threading.Thread(target=call, args=("good", store.append_step, b.id, log[0])),
        ]
        for t in threads:
            t.start()
        for t in [blocker, *threads]:
            t.join()
    finally:
        event.remove(store.db.engine, "commit", slow_commit)
    assert isinstance(results["wrong step"], StoreError) or isinstance(results["good"], StoreError)
    # Whichever ran first: the good one committed, the refused one changed nothing.
    assert store.steps(b.id) == log[:1] and store.get_session(b.id).step_count == 1
    assert store.steps(a.id) == log[:1]


def test_a_known_session_is_appended_to_without_reading_it_first(store: Store) -> None:
    from sqlalchemy import event

    info = store.create_session(SessionSpec(name="k", learner="random"))
    now = datetime.now(UTC)
    steps = records(3)
    statements: list[str] = []

    def seen(_conn: object, _cursor: object, statement: str, *_args: object) -> None:
        statements.append(statement.lstrip().split()[0].upper())

    known = info
    event.listen(store.db.engine, "before_cursor_execute", seen)
    try:
        for n, record in enumerate(steps):
            nxt = Pending(proposal_id=f"k:{n + 1}", step=n + 1, proposed_at=now, deadline=None)
            known = store.append_step(info.id, record, next_pending=nxt, known=known)
    finally:
        event.remove(store.db.engine, "before_cursor_execute", seen)
    assert "SELECT" not in statements, statements
    # What it hands back is what the row now holds, counters and pending proposal alike.
    assert known == store.get_session(info.id)
    assert known.step_count == 3 and known.interventions == sum(r.intervened for r in steps)
    assert store.steps(info.id) == steps


def test_a_stale_known_session_is_refused_and_changes_nothing(store: Store) -> None:
    info = store.create_session(SessionSpec(name="s", learner="random"))
    steps = records(2)
    stale = info  # at step 0, while the row moves on (another writer, or a takeover)
    store.append_step(info.id, steps[0])
    with pytest.raises(StoreError, match="has 1 steps; the next one is step 1, not step 0"):
        store.append_step(info.id, steps[0], known=stale)
    ended = store.set_status(info.id, "ended")
    with pytest.raises(StoreError, match="has ended"):
        store.append_step(info.id, steps[1], known=replace(ended, status=info.status))
    after = store.get_session(info.id)
    assert (after.step_count, after.status) == (1, ended.status)
    assert store.steps(info.id) == steps[:1]
