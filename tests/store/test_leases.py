"""Migration 0007: the ``deferred_rounds`` column an older server wrote still reads; the lease table."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import select, update

from app.domain import SessionSpec
from app.store import Database, Store, StoreError
from app.store.rows import SESSIONS


def _to(database: Database, revision: str) -> None:
    from alembic import command

    from app.store.database import alembic_config

    with database.writer.connect() as conn:
        cfg = alembic_config()
        cfg.attributes["connection"] = conn
        command.downgrade(cfg, revision)
        conn.commit()


def _deferred(database: Database, sid: str) -> bool:
    with database.engine.connect() as conn:
        return bool(conn.execute(select(SESSIONS.c.deferred_rounds).where(SESSIONS.c.id == sid)).scalar_one())


def test_sessions_of_every_server_read_the_same_whatever_their_deferred_rounds(database: Database) -> None:
    store = Store(database)
    spec = SessionSpec(name="old", learner="sparc")
    new = store.create_session(spec).id
    older = store.create_session(spec).id
    store.close()
    assert _deferred(database, new) is False  # a session now learns each decision whole
    with database.writer.begin() as conn:  # as a server that put its learner's rounds off wrote it
        conn.execute(update(SESSIONS).where(SESSIONS.c.id == older).values(deferred_rounds=True))
    store = Store(database)
    assert store.get_session(new).spec == store.get_session(older).spec == spec.validate()
    store.close()
    _to(database, "0006_profile_change")  # and one stored before the column existed
    database.upgrade()
    store = Store(database)
    try:
        assert store.get_session(new).spec == store.get_session(older).spec == spec.validate()
    finally:
        store.close()


T0 = datetime(2026, 12, 14, 12, 0, tzinfo=UTC)


def test_one_process_holds_a_lease_until_it_expires(store: Store) -> None:
    sid = store.create_session(SessionSpec(name="leased")).id
    leases = store.leases
    assert leases.holder(sid) is None
    assert leases.acquire(sid, "a", now=T0, ttl_s=5)[0] == "a"
    assert leases.acquire(sid, "b", now=T0 + timedelta(seconds=4), ttl_s=5)[0] == "a"  # not yet
    assert leases.acquire(sid, "a", now=T0 + timedelta(seconds=4), ttl_s=5)[0] == "a"  # its own: kept
    assert leases.renew("a", now=T0 + timedelta(seconds=8), ttl_s=5) == {sid}  # held till 13 s
    assert leases.acquire(sid, "b", now=T0 + timedelta(seconds=12), ttl_s=5)[0] == "a"
    # a stops renewing (it died): once its lease has run out, b takes the session over.
    holder, until = leases.acquire(sid, "b", now=T0 + timedelta(seconds=13), ttl_s=5)
    assert holder == "b" and until == T0 + timedelta(seconds=18)
    assert leases.renew("a", now=T0 + timedelta(seconds=14), ttl_s=5) == set()  # a has lost it
    leases.release("b")
    assert leases.holder(sid) is None
    assert leases.acquire(sid, "a", now=T0 + timedelta(seconds=14), ttl_s=5)[0] == "a"


def test_a_lease_needs_a_session_and_an_aware_time(store: Store) -> None:
    with pytest.raises(StoreError):
        store.leases.acquire("no-such-session", "a", now=T0, ttl_s=5)
    with pytest.raises(StoreError, match="aware"):
        store.leases.renew("a", now=datetime(2026, 1, 1), ttl_s=5)  # a naive time is refused
