"""The rules a live service is built with: each one an object with a few named hooks.

:class:`~app.live.service.LiveService` runs sessions: it loads them, applies decisions and
time-outs, commits and publishes. Everything a particular server adds to that is a
:class:`Policy` passed in at construction (``LiveService(store, policies=[...])``): who may start
one more session, what happens when a countdown runs out while nobody watches, when a session
pauses or ends by itself after a step, which process drives a session. A policy overrides the
hooks it needs; the others do nothing. The service calls every policy's hook, in the order given,
at these points, and only these:

============================  ==============================================================
hook                          when (and what the policy may do)
============================  ==============================================================
``start(service)``, ``stop``  the service starts or stops (a policy's own thread, e.g. leases)
``may_start(owner)``          before a session is created or a paused one resumed, under the
                              service's one start lock: raise to refuse (``LimitReached``)
``seen(session_id)``          someone asked about the session (a request, a stream's snapshot)
``take(session_id)``          before the service loads a session, and right after it created
                              one: raise ``NotOwner`` when another process drives it
``check(session_id)``         before anything changes a session in memory (a decision, a
                              time-out, pause, resume, end, an exclusion): raise to refuse
``dropped(session_id)``       the service no longer drives the session (it ended)
``at_deadline(live)``         a countdown ran out: ``False`` pauses the session instead of
                              running the proposal
``after_step(live, record)``  a step was committed and published: ``Status.PAUSED`` or
                              ``Status.ENDED`` to pause or end the session now
============================  ==============================================================

The hooks that take a live session run under its lock, in the thread that holds it; they must not
call the service back for that session. The policies of this module serve every server; the
study's (:class:`~app.studies.live.StudySteps`) and the leases' (:class:`~app.live.leased.Leases`)
live beside what they serve.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.domain import Condition, DecisionKind, Status
from app.engine import StepRecord
from app.live.broker import Broker
from app.live.clock import Clock
from app.live.errors import LimitReached
from app.live.session import LiveSession
from app.store import Store

if TYPE_CHECKING:  # the service is built with policies: it imports this module, not the reverse
    from app.live.service import LiveService


class Policy:
    """A rule of the live service; every hook does nothing until a policy overrides it."""

    def start(self, service: LiveService) -> None:
        """The service starts (after its timer)."""

    def stop(self) -> None:
        """The service has stopped."""

    def may_start(self, owner: str | None) -> None:
        """Raise to refuse one more running session of ``owner``."""

    def seen(self, session_id: str) -> None:
        """Someone asked about the session now."""

    def take(self, session_id: str) -> None:
        """Raise :class:`~app.live.errors.NotOwner` if this process may not drive the session."""

    def check(self, session_id: str) -> None:
        """Raise to refuse a change to a session in memory."""

    def dropped(self, session_id: str) -> None:
        """The session is no longer driven by this service."""

    def at_deadline(self, live: LiveSession) -> bool:
        """Whether the proposal whose countdown ran out runs (``False``: the session pauses)."""
        return True

    def after_step(self, live: LiveSession, record: StepRecord) -> Status | None:
        """``Status.PAUSED`` or ``Status.ENDED`` to change the session after a committed step."""
        return None


class Limits(Policy):
    """At most ``per_user`` running sessions per person and ``total`` on the server (``None``: no
    bound); a paused session does not count (``docs/security.md``)."""

    def __init__(self, store: Store, *, per_user: int | None = None, total: int | None = None) -> None:
        self.store = store
        self.per_user = per_user
        self.total = total

    def may_start(self, owner: str | None) -> None:
        """Refuse one more running session past the per-person or the server's limit."""
        if self.total is not None:
            running = self.store.count_sessions(status=Status.RUNNING)
            if running >= self.total:
                raise LimitReached(
                    f"the server runs {running} sessions, its limit: pause or end one first, or try later"
                )
        if self.per_user is not None and owner is not None:
            mine = self.store.count_sessions(status=Status.RUNNING, owner=owner)
            if mine >= self.per_user:
                raise LimitReached(
                    f"you have {mine} running sessions, the limit: pause or end one to start another"
                )


class IdlePause(Policy):
    """A session that no stream follows and nobody called for ``after_s`` pauses at its next
    time-out instead of running it: a page closed and a script gone do not leave a session timing
    out forever (``docs/security.md``)."""

    def __init__(self, clock: Clock, broker: Broker, after_s: float) -> None:
        self.clock = clock
        self.broker = broker
        self.after_s = after_s
        self._seen: dict[str, float] = {}
        """When someone last asked about each session (one entry per session the service drives;
        a plain dict: each read and write of one key is atomic)."""

    def seen(self, session_id: str) -> None:
        """Someone asked about the session now."""
        self._seen[session_id] = self.clock.now()

    def dropped(self, session_id: str) -> None:
        """Forget the session."""
        self._seen.pop(session_id, None)

    def at_deadline(self, live: LiveSession) -> bool:
        """Run the proposal unless nobody follows the session and nobody called for ``after_s``."""
        if self.broker.subscribers(live.id) > 0:
            return True
        seen = self._seen.setdefault(live.id, self.clock.now())
        return self.clock.now() - seen < self.after_s


class AttentionPause(Policy):
    """The attention guard's pause: after so many time-outs in a row that nobody seems to be
    supervising (the session's ``guard.pause_after_timeouts``), a supervised session pauses with
    the proposal after them waiting (``docs/supervision.md``). The guard's rolling figures and its
    asking for a choice are the session's own state (:class:`~app.live.attention.AttentionGuard`)."""

    def after_step(self, live: LiveSession, record: StepRecord) -> Status | None:
        """Pause after the time-out that made the run long enough."""
        if record.decision is not DecisionKind.TIMED_OUT or not live.guard.should_pause():
            return None
        if live.stored.spec.condition is not Condition.SUPERVISED:
            return None
        live.guard.pausing(record.step)
        return Status.PAUSED
