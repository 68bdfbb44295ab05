"""A decision run in the event loop's own thread, when nothing would make it wait there long.

Handing a decision to a live worker and its answer back costs two thread hops and two hand-overs
of the interpreter's lock, and with a cheap learner these were the largest part of a decision's
server CPU (``docs/scaling.md``, "The decision in the event loop's thread"). So a decision runs in
the calling thread (the event loop's) when it can start at once and is expected to be short:

- the session is in memory and its lock is free: no time-out, owed round or other decision of it
  is running (they all hold it). Its commit is then this thread's own when the writer is idle
  (``Writer.run``), else it joins the group under way, a wait of about one commit;
- the session's decisions of its kind (an accept, or an override: a ``sparc`` learner takes its
  surprise updates after an override) took less than ``budget_s`` (2 ms) lately: an exponential
  average of their times, wherever they ran. A kind the session has not decided yet runs on a
  worker (a young learner's first override is its slowest decision). A slow learner, a slow disk
  or a catch-up then moves that session's decisions of that kind to the workers, and the event
  loop, which also serves every page and event stream, is not held long; times taken on the
  workers bring them back once they are short again.

Anything else returns :data:`NOT_NOW` and the caller hands the call to a live worker, as before.
The decision itself is the same call either way (:meth:`~app.live.service.LiveService.decide`,
under the session's lock, committed before it returns), so what is stored, answered and
published is the same; only the thread differs. While it runs it counts as a live worker's job
(the learner's deferred rounds wait for it, as for a worker's decision).
"""

from __future__ import annotations

import asyncio
import math
import time
import weakref
from collections.abc import Callable
from typing import Any, Final, TypeVar

from app.domain import Action
from app.live.service import LiveService
from app.live.session import LiveSession

T = TypeVar("T")

#: A session's decisions of a kind that lately took longer than this, on average, run on the
#: live workers (s).
BUDGET_S = 0.002
#: The weight of the latest decision in the average of a session's decision times.
WEIGHT = 0.25


class _NotNow:
    def __repr__(self) -> str:
        return "NOT_NOW"


NOT_NOW: Final = _NotNow()
"""What :meth:`Inline.run` returns when the call must go to a live worker instead."""


class Inline:
    """Runs a session's decision in the calling thread when it would not hold it long."""

    def __init__(
        self,
        live: LiveService,
        *,
        enabled: bool = True,
        budget_s: float = BUDGET_S,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.live = live
        self.enabled = enabled
        self.budget_s = budget_s
        self._clock = clock
        self._times: weakref.WeakKeyDictionary[LiveSession, dict[bool, float]] = weakref.WeakKeyDictionary()
        """Per session in memory, per kind (an override or not), its decisions' average time (s)."""
        self.ran = 0
        """Calls run here (for tests and benchmarks)."""
        self.handed = 0
        """Calls that went to a live worker."""

    def run(self, session_id: str, fn: Callable[..., T], /, *args: Any, action: Any = None) -> T | _NotNow:
        """``fn(*args)`` here if the session's decision (of ``action``, ``None``: accept) can start at
        once and is expected to be short; else :data:`NOT_NOW`."""
        session = self._session(session_id)
        if session is None:
            self.handed += 1
            return NOT_NOW
        return self._here(session, _overrides(session, action), fn, *args)

    async def call(self, session_id: str, fn: Callable[..., T], /, *args: Any, action: Any = None) -> T:
        """``fn(*args)`` here when it would not wait or run long, else on a live worker (awaited)."""
        session = self._session(session_id)
        if session is None:
            self.handed += 1
            return await asyncio.wrap_future(self.live.submit(fn, *args))
        kind = _overrides(session, action)
        result = self._here(session, kind, fn, *args)
        if not isinstance(result, _NotNow):
            return result
        return await asyncio.wrap_future(self.live.submit(self._timed, session, kind, fn, *args))

    def expected_s(self, session: LiveSession, overrides: bool) -> float:
        """The average time of the session's recent decisions of the kind (infinite before its first:
        it runs on a worker)."""
        times = self._times.get(session)
        return math.inf if times is None else times.get(overrides, math.inf)

    def _session(self, session_id: str) -> LiveSession | None:
        return self.live.registry.get(session_id) if self.enabled else None

    def _here(self, session: LiveSession, kind: bool, fn: Callable[..., T], /, *args: Any) -> T | _NotNow:
        if self.expected_s(session, kind) > self.budget_s or not session.lock.acquire(blocking=False):
            self.handed += 1
            return NOT_NOW
        try:
            with self.live.settler.working():
                result = self._timed(session, kind, fn, *args)
        finally:
            session.lock.release()
        self.ran += 1
        return result

    def _timed(self, session: LiveSession, kind: bool, fn: Callable[..., T], /, *args: Any) -> T:
        start = self._clock()
        try:
            return fn(*args)
        finally:
            took = self._clock() - start
            times = self._times.setdefault(session, {})
            before = times.get(kind)
            times[kind] = took if before is None else before + WEIGHT * (took - before)


def _overrides(session: LiveSession, action: Any) -> bool:
    """Whether ``action`` overrides the session's pending proposal (a bad one counts as one)."""
    if action is None:
        return False
    pending = session.proposal
    try:
        return pending is None or Action.parse(action) != pending.action
    except ValueError:
        return True
