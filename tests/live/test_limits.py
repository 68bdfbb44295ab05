"""Sessions that never stop by themselves (finding): limits on running sessions, and the idle pause.

A session nobody watches (no event stream) and nobody calls pauses at its next time-out instead of
running it; limits bound how many run per person and on the server.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import pytest

from app.domain import Status
from app.live.broker import Broker
from app.live.clock import FakeClock
from app.live.errors import LimitReached
from app.live.policies import IdlePause, Limits
from app.live.service import LiveService
from app.store import Store
from tests.live.conftest import spec


def limited(
    make_live: Callable[..., LiveService], make_store: Callable[[], Store], **bounds: int
) -> LiveService:
    store = make_store()
    return make_live(store=store, policies=[Limits(store, **bounds)])


def idle_pausing(make_live: Callable[..., LiveService], clock: FakeClock, after_s: float) -> LiveService:
    broker = Broker()
    return make_live(broker=broker, policies=[IdlePause(clock, broker, after_s)])


def test_the_per_person_limit(make_live: Callable[..., LiveService], make_store: Callable[[], Store]) -> None:
    live = limited(make_live, make_store, per_user=2)
    first = live.create(spec(), owner="ada")
    live.create(spec(), owner="ada")
    with pytest.raises(LimitReached, match="you have 2 running sessions"):
        live.create(spec(), owner="ada")
    assert live.create(spec(), owner="bob").owner == "bob"  # another person's own limit
    live.pause(first.id)
    third = live.create(spec(), owner="ada")  # a paused session does not count
    with pytest.raises(LimitReached):
        live.resume(first.id)  # resuming would make three
    live.end(third.id)
    assert live.resume(first.id).status is Status.RUNNING
    assert len(live.list_sessions(owner="ada")) == 3


def test_the_servers_limit(make_live: Callable[..., LiveService], make_store: Callable[[], Store]) -> None:
    live = limited(make_live, make_store, total=2)
    live.create(spec(), owner="ada")
    live.create(spec(), owner="bob")
    with pytest.raises(LimitReached, match="the server runs 2 sessions"):
        live.create(spec(), owner="cy")
    assert len(live.list_sessions()) == 2  # nothing was created


def test_an_unwatched_session_pauses_at_its_next_time_out(
    make_live: Callable[..., LiveService], clock: FakeClock
) -> None:
    live = idle_pausing(make_live, clock, 10.0)
    info = live.create(spec(countdown_s=3.0), owner="ada")
    for _ in range(3):  # nobody calls: the timer runs time-outs for 9 s
        clock.advance(3.0)
        live.expire_due()
    assert live.store.get_session(info.id).step_count == 3
    clock.advance(3.0)  # 12 s without a call: the next deadline pauses instead of running
    live.expire_due()
    paused = live.store.get_session(info.id)
    assert (paused.status, paused.step_count) == (Status.PAUSED, 3)
    assert paused.pending is not None and paused.pending.deadline is None  # the proposal waits
    clock.advance(60)
    assert live.expire_due() == 0 and live.store.get_session(info.id).step_count == 3
    assert live.resume(info.id).status is Status.RUNNING  # and goes on when someone is back


def test_a_call_or_an_open_stream_keeps_it_running(
    make_live: Callable[..., LiveService], clock: FakeClock
) -> None:
    live = idle_pausing(make_live, clock, 10.0)
    # The attention guard would pause after 10 time-outs in a row: off here, it is not what is tested.
    quiet = {"pause_after_timeouts": 0}
    called = live.create(spec(countdown_s=3.0, guard=quiet), owner="ada")
    watched = live.create(spec(countdown_s=3.0, guard=quiet), owner="ada")
    loop = asyncio.new_event_loop()

    async def follow() -> object:
        return live.broker.subscribe(watched.id)

    subscription = loop.run_until_complete(follow())
    try:
        for _ in range(10):  # 30 s
            clock.advance(3.0)
            live.get(called.id)  # someone asks about this one every time
            live.expire_due()
        for info in (called, watched):
            now = live.store.get_session(info.id)
            assert (now.status, now.step_count) == (Status.RUNNING, 10)
    finally:
        subscription.close()  # type: ignore[attr-defined]
        loop.close()
