"""The live layer runs a decision's regular learning round after the response (issue 15)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import torch

from app.live.rounds import settle
from app.live.service import LiveService
from tests.live.conftest import spec

OTHER = {0: "waving", 1: "proposition", 2: "encouragement"}


def wait_settled(service: LiveService, sid: str) -> None:
    """Until the session's owed round has run (the worker's, or run here if it has not yet)."""
    live = service.registry.get(sid)
    assert live is not None
    settle(live)  # takes the session's lock: after the worker's, or instead of it
    assert live.interaction.owed == 0


def test_decisions_owe_their_regular_round_and_a_restart_replays_it_bit_for_bit(
    make_live: Callable[..., LiveService],
) -> None:
    first = make_live()
    info = first.create(spec(learner="sparc", countdown_s=None))
    sid = info.id
    assert info.spec.deferred_rounds  # new sessions defer
    for i in range(24):
        p = first.proposal(sid)
        first.decide(sid, p.proposal_id, OTHER[p.action] if i % 5 == 0 else None)
    pending = first.proposal(sid)
    wait_settled(first, sid)
    live = first.registry.get(sid)
    assert live is not None
    state = live.interaction.learner.state_dict()
    first.stop()

    second = make_live()
    again = second.proposal(sid)  # rebuilt from the log: the same proposal, then the owed round
    assert again.proposal_id == pending.proposal_id and again.scores == pending.scores
    wait_settled(second, sid)
    rebuilt = second.registry.get(sid)
    assert rebuilt is not None
    other = rebuilt.interaction.learner.state_dict()
    assert torch.equal(state["params"], other["params"]) and state["adam"]["step"] == other["adam"]["step"]
    assert second.decide(sid, again.proposal_id, None).step.step == 24


def test_a_session_stored_before_keeps_learning_inline(make_live: Callable[..., LiveService]) -> None:
    service = make_live()
    sid = service.create(spec(learner="sparc", countdown_s=None, deferred_rounds=False)).id
    for _ in range(4):
        service.decide(sid, service.proposal(sid).proposal_id, None)
        live = service.registry.get(sid)
        assert live is not None and live.interaction.owed == 0 and not live.interaction.defers
    assert not service.get(sid).spec.deferred_rounds


def _owing(service: LiveService) -> str:
    """A sparc session whose last decision (an override: a surprise) owes learner work."""
    sid = service.create(spec(learner="sparc", countdown_s=None)).id
    for _ in range(12):
        p = service.proposal(sid)
        service.decide(sid, p.proposal_id, OTHER[int(p.action or 0)])
    return sid


def _until(condition: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def test_the_owed_round_runs_on_its_own_thread_once_the_workers_are_idle(
    make_live: Callable[..., LiveService],
) -> None:
    service = make_live()
    service.settler.patience_s = 60.0  # never "too long" here: only idleness lets it run
    gate = threading.Event()
    try:
        job = service.submit(gate.wait)  # a decision of another session, say, still running
        sid = _owing(service)
        live = service.registry.get(sid)
        assert live is not None
        time.sleep(0.2)
        assert live.interaction.owes  # it waits for the workers
    finally:
        gate.set()  # (also if it failed: stopping the service waits for the job)
    job.result(timeout=10)
    # ...and runs once they are idle, on the settler's thread (which counts it just after the round).
    assert _until(lambda: not live.interaction.owes and service.settler.settled >= 1)


def test_an_owed_round_waits_for_busy_workers_no_longer_than_its_patience(
    make_live: Callable[..., LiveService],
) -> None:
    service = make_live()
    service.settler.patience_s = 0.05
    gate = threading.Event()
    try:
        service.submit(gate.wait)  # the workers never go idle
        sid = _owing(service)
        live = service.registry.get(sid)
        assert live is not None
        assert _until(lambda: not live.interaction.owes)
    finally:
        gate.set()


def test_a_session_waits_in_the_settlers_queue_once_however_often_it_owes(
    make_live: Callable[..., LiveService],
) -> None:
    service = make_live()
    service.settler.patience_s = 60.0
    gate = threading.Event()
    try:
        service.submit(gate.wait)  # busy: nothing is taken up but the first
        sids = [_owing(service) for _ in range(2)]
        lives = [service.registry.get(sid) for sid in sids]
        assert all(live is not None and live.interaction.owes for live in lives)
        for _ in range(50):
            for live in lives:
                service.settler.later(live)  # type: ignore[arg-type]
        assert service.settler.waiting <= 2  # not 100: a never-idle server's queue stays bounded
    finally:
        gate.set()
    assert _until(lambda: not any(live.interaction.owes for live in lives if live is not None))
