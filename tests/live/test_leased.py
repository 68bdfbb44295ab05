"""Live services with the leases policy: one drives a session, the other refuses, then takes it over once
the lease has run out; the one that lost it stops driving it. Two services on one SQLite file here
(``tests/web/test_two_processes.py`` runs two real processes on PostgreSQL)."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from app.live.broker import Broker
from app.live.clock import FakeClock
from app.live.errors import NotOwner
from app.live.leased import Leases
from app.live.policies import AttentionPause
from app.live.service import LiveService
from app.store import Store
from tests.live.conftest import spec

LEASE_S = 5.0


@pytest.fixture
def pair(make_store: Callable[[], Store], clock: FakeClock) -> Iterator[tuple[LiveService, ...]]:
    services = []
    for name in "ab":
        store = make_store()
        leases = Leases(store.leases, clock, lease_s=LEASE_S, owner=name)
        services.append(LiveService(store, Broker(), clock=clock, policies=[AttentionPause(), leases]))
    yield tuple(services)
    for service in services:
        service.stop()


def leases_of(service: LiveService) -> Leases:
    (leases,) = (p for p in service.policies if isinstance(p, Leases))
    return leases


def test_one_drives_the_other_takes_over_after_the_lease(
    pair: tuple[LiveService, LiveService], clock: FakeClock
) -> None:
    a, b = pair
    sid = a.create(spec(countdown_s=None)).id
    p = a.proposal(sid)
    a.decide(sid, p.proposal_id, None)
    pending = a.proposal(sid)
    with pytest.raises(NotOwner, match="driven by server process a"):
        b.decide(sid, pending.proposal_id, None)
    assert b.store.get_session(sid).step_count == 1  # the refusal changed nothing

    clock.advance(LEASE_S + 0.1)  # a stalls: it renews nothing
    out = b.decide(sid, pending.proposal_id, None)  # b takes the session over from the log
    assert out.step.step == 1 and b.store.leases.holder(sid)[0] == "b"  # type: ignore[index]
    # a notices at its next renewal that it lost the lease, and drops the session.
    assert leases_of(a).ownership.renew() == {sid}
    a.forget(sid)
    assert a.registry.get(sid) is None
    with pytest.raises(NotOwner):
        a.decide(sid, out.next_proposal.proposal_id, None)  # type: ignore[union-attr]


def test_a_stalled_owner_refuses_decisions_once_its_own_lease_ran_out(
    pair: tuple[LiveService, LiveService], clock: FakeClock
) -> None:
    a, _b = pair
    sid = a.create(spec(countdown_s=None)).id
    clock.advance(LEASE_S + 0.1)
    with pytest.raises(NotOwner, match="no longer holds"):
        a.decide(sid, a.proposal(sid).proposal_id, None)
    assert a.store.get_session(sid).step_count == 0


def test_ending_a_session_releases_its_lease(pair: tuple[LiveService, LiveService]) -> None:
    a, b = pair
    sid = a.create(spec(countdown_s=None)).id
    a.end(sid)
    assert a.store.leases.holder(sid) is None
    assert b.get(sid).status == "ended"


def test_the_lease_setting_is_checked() -> None:
    from pydantic import ValidationError

    from app.config import Settings

    assert Settings(lease_s="null").lease_s is None  # type: ignore[arg-type]
    assert Settings(lease_s=2).lease_s == 2
    with pytest.raises(ValidationError, match="lease_s"):
        Settings(lease_s=0.5)  # shorter than a renewal round trip can be trusted
    with pytest.raises(ValidationError, match="server_id"):
        Settings(server_id="x" * 65)
