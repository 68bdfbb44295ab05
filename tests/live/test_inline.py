"""A decision runs in the calling thread (the event loop's) when it would not wait there long
(``app/live/inline.py``); else on a live worker, with the same result."""

from __future__ import annotations

import asyncio
import math
import threading
import time
from collections.abc import Callable

import pytest

from app.live.inline import NOT_NOW, Inline
from app.live.service import LiveService
from app.live.session import Outcome
from tests.live.conftest import spec

OTHER = {0: "waving", 1: "proposition", 2: "encouragement"}


def decide_and_note(live: LiveService, sid: str, threads: list[int]) -> Callable[[str | None], Outcome]:
    """A decision of ``sid`` that notes the thread it ran in."""

    def decide(action: str | None) -> Outcome:
        threads.append(threading.get_ident())
        return live.decide(sid, live.proposal(sid).proposal_id, action)

    return decide


def test_a_decision_runs_here_is_committed_and_is_the_one_a_worker_makes(
    make_live: Callable[..., LiveService],
) -> None:
    here, there = make_live(), make_live()  # two services, two database files, one spec
    sids = [s.create(spec(learner="sparc", countdown_s=None)).id for s in (here, there)]
    inline, threads = Inline(here, budget_s=60.0), []  # only where it can start matters here
    decide = decide_and_note(here, sids[0], threads)
    # Here the owed rounds never find the workers idle (each decision pays its predecessor's);
    # there the settler runs them: the same records and learner either way.
    here.settler.patience_s = 60.0
    with here.settler.working():
        for i in range(12):
            action = None if i % 3 else OTHER[int(here.proposal(sids[0]).action or 0)]
            if i < 2:  # the session's first override and first accept: on a worker, timed
                assert inline.run(sids[0], decide, action, action=action) is NOT_NOW
                asyncio.run(inline.call(sids[0], decide, action, action=action))
            else:
                ran = inline.run(sids[0], decide, action, action=action)
                assert isinstance(ran, Outcome), f"decision {i} did not run here"
            p = there.proposal(sids[1])
            there.submit(there.decide, sids[1], p.proposal_id, action).result(timeout=30)
    assert threading.get_ident() not in threads[:2] and set(threads[2:]) == {threading.get_ident()}
    assert (inline.ran, inline.handed) == (10, 4)  # each of the first two: not now, then handed
    mine, theirs = (s.store.steps(sid) for s, sid in zip((here, there), sids, strict=True))
    assert len(mine) == 12  # committed before each call returned
    assert [(r.proposed_action, r.executed_action, r.decision) for r in mine] == [
        (r.proposed_action, r.executed_action, r.decision) for r in theirs
    ]
    assert here.proposal(sids[0]).scores == there.proposal(sids[1]).scores


def test_a_session_whose_lock_is_held_waits_on_a_worker_not_here(live: LiveService) -> None:
    sid = live.create(spec(countdown_s=None)).id
    session = live.registry.get(sid)
    assert session is not None
    inline, threads = Inline(live), []
    decide = decide_and_note(live, sid, threads)
    held, release = threading.Event(), threading.Event()

    def hold() -> None:  # a time-out or an owed round of the session, say
        with session.lock:
            held.set()
            release.wait(10)

    holder = threading.Thread(target=hold)
    holder.start()
    try:
        assert held.wait(10)
        assert inline.run(sid, decide, None) is NOT_NOW and threads == []

        async def both() -> Outcome:
            task = asyncio.ensure_future(inline.call(sid, decide, None))
            await asyncio.sleep(0.05)
            assert not task.done()  # waits on the worker, the event loop is free
            release.set()
            return await task

        outcome = asyncio.run(both())
    finally:
        release.set()
        holder.join()
    assert outcome.step.step == 0 and threads[0] != threading.get_ident()
    assert (inline.ran, inline.handed) == (0, 2)


def test_slow_decisions_of_a_kind_go_to_the_workers_until_they_are_short_again(live: LiveService) -> None:
    sid = live.create(spec(countdown_s=None)).id
    session = live.registry.get(sid)
    assert session is not None
    now = [0.0]
    inline, threads = Inline(live, budget_s=0.002, clock=lambda: now[0]), []
    decide = decide_and_note(live, sid, threads)

    def taking(seconds: float) -> Callable[[str | None], Outcome]:
        def run(action: str | None) -> Outcome:
            now[0] += seconds
            return decide(action)

        return run

    assert inline.expected_s(session, False) == math.inf  # never decided: a worker's, timed there
    assert inline.run(sid, taking(0.001), None) is NOT_NOW
    asyncio.run(inline.call(sid, taking(0.001), None))
    assert inline.expected_s(session, False) == 0.001
    assert isinstance(inline.run(sid, taking(0.010), None), Outcome)  # 1 ms: here; this one 10 ms
    assert inline.expected_s(session, False) == pytest.approx(0.00325)
    assert inline.run(sid, taking(0.0), None) is NOT_NOW  # accepts go to the workers now...
    override = OTHER[int(live.proposal(sid).action or 0)]
    asyncio.run(inline.call(sid, taking(0.0), override, action=override))  # the first override
    override = OTHER[int(live.proposal(sid).action or 0)]
    assert isinstance(inline.run(sid, taking(0.0), override, action=override), Outcome)  # not overrides
    for _ in range(2):  # short again on the workers: the average comes down (3.25, 2.44, 1.83 ms)
        asyncio.run(inline.call(sid, taking(0.0), None))
    assert inline.expected_s(session, False) < 0.002
    assert isinstance(inline.run(sid, taking(0.0), None), Outcome)  # ...and back here
    assert len(live.store.steps(sid)) == 7
    assert [t == threading.get_ident() for t in threads] == [False, True, False, True, False, False, True]


def test_switched_off_or_not_in_memory_it_goes_to_a_worker(live: LiveService) -> None:
    sid = live.create(spec(countdown_s=None)).id
    threads: list[int] = []
    decide = decide_and_note(live, sid, threads)
    assert Inline(live, enabled=False).run(sid, decide, None) is NOT_NOW
    assert Inline(live).run("no-such-session", decide, None) is NOT_NOW
    assert threads == [] and live.store.steps(sid) == []
    outcome = asyncio.run(Inline(live, enabled=False).call(sid, decide, None))
    assert outcome.step.step == 0 and threads[0] != threading.get_ident()


def test_an_owed_round_waits_for_a_decision_running_here(live: LiveService) -> None:
    live.settler.patience_s = 60.0  # only idleness lets it run
    sid = live.create(spec(learner="sparc", countdown_s=None)).id
    session = live.registry.get(sid)
    assert session is not None
    other = live.create(spec(learner="sparc", countdown_s=None, seed=8)).id
    inline, seen = Inline(live), []
    asyncio.run(inline.call(other, lambda: None))  # the session's first accept: on a worker, timed

    def long_decision() -> None:  # another session's decision running here
        for _ in range(12):
            p = live.proposal(sid)
            live.decide(sid, p.proposal_id, OTHER[int(p.action or 0)])
        time.sleep(0.2)
        seen.append(session.interaction.owes)  # its owed round has waited for this one

    assert inline.run(other, long_decision) is None  # it ran here
    assert seen == [True]
    deadline = time.monotonic() + 10
    while session.interaction.owes and time.monotonic() < deadline:
        time.sleep(0.005)
    assert not session.interaction.owes  # ...and ran once nothing was running
