"""Leases: which server process drives a live session, until when (``docs/scaling.md``).

A lease row names its owner (a server process's id) and an expiry. A process *acquires* a
session's lease when there is none, when it is its own, or when the owner's has expired (the owner
died or stalled); it *renews* all of its leases together, well before they expire; a graceful
stop *releases* them. Each change is one statement through the one writer, so two processes
racing for the same session cannot both win: the row's primary key and the statement's condition
decide, in the database. Times are the processes' clocks (UTC): on several hosts the lease must
be much longer than their clock skew.
"""

from __future__ import annotations

from datetime import datetime, timedelta
from typing import cast

from sqlalchemy import Table, delete, select, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.engine import Connection

from app.store.database import Database, translate_errors
from app.store.models import SessionLeaseModel
from app.store.rows import aware
from app.store.writer import Writer

LEASES = cast(Table, SessionLeaseModel.__table__)


class Leases:
    """The lease table of one database: writes through the store's writer, reads on any thread."""

    def __init__(self, db: Database, writer: Writer) -> None:
        self._db = db
        self._writer = writer

    def acquire(self, session_id: str, owner: str, *, now: datetime, ttl_s: float) -> tuple[str, datetime]:
        """Take (or keep) the session's lease for ``owner`` unless another holds it unexpired.

        Returns the holder and its expiry after the call: ``owner`` if it got it (a session that
        does not exist is a :class:`~app.store.StoreError`).
        """
        now = aware(now, "now")
        until = now + timedelta(seconds=ttl_s)
        dialect = sqlite if self._db.is_sqlite else postgresql
        stmt = dialect.insert(LEASES).values(session_id=session_id, owner=owner, expires_at=until)
        stmt = stmt.on_conflict_do_update(
            index_elements=[LEASES.c.session_id],
            set_={"owner": owner, "expires_at": until},
            where=(LEASES.c.owner == owner) | (LEASES.c.expires_at <= now),
        )

        def write(conn: Connection) -> tuple[str, datetime]:
            conn.execute(stmt)
            row = conn.execute(
                select(LEASES.c.owner, LEASES.c.expires_at).where(LEASES.c.session_id == session_id)
            ).one()
            return str(row.owner), row.expires_at

        return self._writer.run(write, f"taking the lease of session {session_id}")

    def renew(self, owner: str, *, now: datetime, ttl_s: float) -> set[str]:
        """Extend every unexpired lease of ``owner``; the sessions it still holds."""
        now = aware(now, "now")
        until = now + timedelta(seconds=ttl_s)
        stmt = (
            update(LEASES)
            .where(LEASES.c.owner == owner, LEASES.c.expires_at > now)
            .values(expires_at=until)
            .returning(LEASES.c.session_id)
        )

        def write(conn: Connection) -> set[str]:
            return {str(r[0]) for r in conn.execute(stmt)}

        return self._writer.run(write, f"renewing the leases of {owner}")

    def release(self, owner: str, session_id: str | None = None) -> None:
        """Give up ``owner``'s lease of one session (``None``: all of them)."""
        stmt = delete(LEASES).where(LEASES.c.owner == owner)
        if session_id is not None:
            stmt = stmt.where(LEASES.c.session_id == session_id)
        self._writer.run(lambda conn: conn.execute(stmt), f"releasing the leases of {owner}")

    def holder(self, session_id: str) -> tuple[str, datetime] | None:
        """Who holds the session's lease and until when (expired or not); ``None``: nobody."""
        query = select(LEASES.c.owner, LEASES.c.expires_at).where(LEASES.c.session_id == session_id)
        with translate_errors("reading a lease"), self._db.engine.connect() as conn:
            row = conn.execute(query).one_or_none()
        return None if row is None else (str(row.owner), row.expires_at)
