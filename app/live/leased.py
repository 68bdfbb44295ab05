"""Live sessions spread over several server processes on one database: the :class:`Leases` policy.

Each live session is driven by exactly one process: the one that holds its lease
(:mod:`app.store.leases`). A process takes the lease when it first loads the session (creating it,
or rebuilding it from its log), renews all of its leases on a thread every third of the lease, and
stops driving a session whose lease it lost (it stalled past the expiry and another took over).
A request for a session another process holds gets :class:`~app.live.errors.NotOwner` (409), so
the client (or a router in front) asks that one; once the holder has died, its leases expire and
the next request anywhere takes the session over, rebuilt from its log: every acknowledged
decision is in it (committed before it was acknowledged), and the log's ``(session, step)`` key
refuses a second write of a step, should a stalled owner still try one.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import uuid
from collections.abc import Callable
from datetime import UTC, datetime
from typing import TYPE_CHECKING

from app.live.clock import Clock
from app.live.errors import NotOwner
from app.live.policies import Policy
from app.store.leases import Leases as LeaseTable

if TYPE_CHECKING:
    from app.live.service import LiveService

log = logging.getLogger(__name__)


def process_id() -> str:
    """A name for this server process: host, pid and a random part (a restarted pid differs)."""
    return f"{socket.gethostname()[:30]}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


class Ownership:
    """This process's leases: taken, checked, renewed on a thread, released at the end."""

    def __init__(self, leases: LeaseTable, owner: str, clock: Clock, lease_s: float) -> None:
        self.leases, self.owner, self.clock, self.lease_s = leases, owner, clock, lease_s
        self._held: dict[str, float] = {}
        """Session → when its lease runs out, as this process last renewed it (clock seconds)."""
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _now(self) -> datetime:
        return datetime.fromtimestamp(self.clock.now(), UTC)

    def claim(self, session_id: str) -> None:
        """Take the session's lease; :class:`NotOwner` if another process holds it unexpired."""
        started = self.clock.now()
        holder, until = self.leases.acquire(session_id, self.owner, now=self._now(), ttl_s=self.lease_s)
        if holder != self.owner:
            raise NotOwner(
                f"session {session_id} is driven by server process {holder} until "
                f"{until:%H:%M:%S} UTC: ask that one, or again after then"
            )
        with self._lock:
            self._held[session_id] = started + self.lease_s

    def check(self, session_id: str) -> None:
        """:class:`NotOwner` unless this process still holds the session's lease (no database read)."""
        with self._lock:
            until = self._held.get(session_id, 0.0)
        if until <= self.clock.now():
            raise NotOwner(f"this server process no longer holds the lease of session {session_id}")

    def release(self, session_id: str | None = None) -> None:
        """Give up one lease (``None``: all of them)."""
        with self._lock:
            if session_id is None:
                self._held.clear()
            else:
                self._held.pop(session_id, None)
        self.leases.release(self.owner, session_id)

    def renew(self) -> set[str]:
        """Extend every lease held; the sessions whose lease was lost."""
        started = self.clock.now()
        kept = self.leases.renew(self.owner, now=self._now(), ttl_s=self.lease_s)
        with self._lock:
            lost = set(self._held) - kept
            for sid in lost:
                del self._held[sid]
            for sid in self._held:
                self._held[sid] = started + self.lease_s
        return lost

    def start(self, on_lost: Callable[[str], None]) -> None:
        """Renew every third of the lease on a thread; ``on_lost(session_id)`` for each one lost."""

        def loop() -> None:
            while not self._stop.wait(self.lease_s / 3):
                try:
                    for sid in self.renew():
                        on_lost(sid)
                except Exception:  # the database is away: the leases run out, others take over
                    log.exception("renewing the leases of %s failed", self.owner)

        self._thread = threading.Thread(target=loop, name="sparc-leases", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop renewing and release every lease (a graceful stop hands the sessions on at once)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self.release()


class Leases(Policy):
    """The live service drives only the sessions whose lease this process holds (``docs/scaling.md``)."""

    def __init__(self, leases: LeaseTable, clock: Clock, *, lease_s: float, owner: str | None = None) -> None:
        self.ownership = Ownership(leases, owner or process_id(), clock, lease_s)

    def start(self, service: LiveService) -> None:
        """Renew the leases on a thread; a session whose lease was lost is dropped from memory."""

        def lost(session_id: str) -> None:
            log.warning("lost the lease of session %s: another server process drives it", session_id)
            service.forget(session_id)

        self.ownership.start(lost)

    def stop(self) -> None:
        """Stop renewing and hand every session on (release the leases)."""
        self.ownership.stop()

    def take(self, session_id: str) -> None:
        """Take the session's lease before it is loaded (or once it is created)."""
        self.ownership.claim(session_id)

    def check(self, session_id: str) -> None:
        """Refuse a change unless this process still holds the lease (no database read)."""
        self.ownership.check(session_id)

    def dropped(self, session_id: str) -> None:
        """Release the lease of a session that ended."""
        self.ownership.release(session_id)
