"""The event broker: fans a session's events out to the streams that follow it.

Publishing is thread-safe and never blocks: a worker thread hands each event to the subscriber's
event loop with ``call_soon_threadsafe``. The live layer publishes only after the commit, while it
holds the session's lock, so every stream sees one session's events in order.

Streams are bounded (``per_owner``, ``per_session``; ``SPARC_MAX_STREAMS_PER_USER`` and
``SPARC_MAX_STREAMS_PER_SESSION``): one trainee opened 2,100 streams on their own session, and the
server's other requests waited seconds behind them. A subscription beyond a bound is refused
(:class:`~app.live.errors.TooManyStreams`, 429) before anything is sent.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any, Literal

from app.live.errors import TooManyStreams

EventKind = Literal[
    "snapshot", "step", "proposal", "status", "exclusion", "performing", "performed", "observation"
]

#: A stream that falls this far behind is dropped; its browser reconnects and gets a snapshot.
MAX_BACKLOG = 1000


@dataclass(frozen=True, slots=True)
class Event:
    """One event of one session; ``seq`` grows by one per event of the session."""

    session_id: str
    seq: int
    kind: EventKind
    data: Any
    encoded: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    """Filled by whoever serialises the event, so that every stream shares one serialisation."""


CLOSED = Event("", -1, "status", None)
"""Put in a subscription's queue when it ends (shutdown or too slow a consumer)."""


class Subscription:
    """A queue of one session's events for one stream, living on one event loop."""

    def __init__(
        self, broker: Broker, session_id: str, loop: asyncio.AbstractEventLoop, owner: str | None = None
    ) -> None:
        self.broker = broker
        self.session_id = session_id
        self.owner = owner
        """Who opened it (their streams are counted together); ``None``: the server's own."""
        self.loop = loop
        self.queue: asyncio.Queue[Event] = asyncio.Queue()
        self.closed = False

    def _put(self, event: Event) -> None:
        # Runs on the subscriber's loop.
        if self.closed:
            return
        if event is CLOSED:
            self.closed = True
        elif self.queue.qsize() >= MAX_BACKLOG:
            self.closed = True
            event = CLOSED
        self.queue.put_nowait(event)

    async def get(self) -> Event:
        """The next event (``CLOSED`` when the subscription ended)."""
        return await self.queue.get()

    def close(self) -> None:
        """Stop receiving events."""
        self.broker.unsubscribe(self)


class Broker:
    """Subscriptions per session; ``publish`` from any thread."""

    def __init__(self, *, per_owner: int | None = None, per_session: int | None = None) -> None:
        """``per_owner``: streams one person may have open at once; ``per_session``: streams that
        may follow one session (``None``: no bound)."""
        self.per_owner = per_owner
        self.per_session = per_session
        self._lock = threading.Lock()
        self._subs: dict[str, set[Subscription]] = defaultdict(set)
        self._owned: dict[str, int] = defaultdict(int)
        self._closed = False

    def subscribe(self, session_id: str, *, owner: str | None = None) -> Subscription:
        """A new subscription on the running event loop, counted as ``owner``'s; raises
        :class:`~app.live.errors.TooManyStreams` beyond a bound, and then nothing is counted."""
        sub = Subscription(self, session_id, asyncio.get_running_loop(), owner)
        with self._lock:
            if self._closed:
                sub.closed = True
                sub.queue.put_nowait(CLOSED)
                return sub
            following = len(self._subs.get(session_id, ()))
            if self.per_session is not None and following >= self.per_session:
                raise TooManyStreams(
                    f"{following} event streams already follow this session (at most {self.per_session}); "
                    "close one (a tab of the live page) first"
                )
            if owner is not None and self.per_owner is not None and self._owned[owner] >= self.per_owner:
                raise TooManyStreams(
                    f"{owner!r} has {self._owned[owner]} event streams open (at most {self.per_owner}); "
                    "close one (a tab of the live page) first"
                )
            self._subs[session_id].add(sub)
            if owner is not None:
                self._owned[owner] += 1
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        """Forget a subscription (idempotent)."""
        with self._lock:
            subs = self._subs.get(sub.session_id)
            if subs is None or sub not in subs:
                return
            subs.discard(sub)
            if not subs:
                del self._subs[sub.session_id]
            if sub.owner is not None:
                self._owned[sub.owner] -= 1
                if not self._owned[sub.owner]:
                    del self._owned[sub.owner]

    def subscribers(self, session_id: str) -> int:
        """How many streams follow a session."""
        with self._lock:
            return len(self._subs.get(session_id, ()))

    def publish(self, event: Event) -> None:
        """Hand an event to every stream of its session; never blocks."""
        with self._lock:
            subs = list(self._subs.get(event.session_id, ()))
        for sub in subs:
            try:
                sub.loop.call_soon_threadsafe(sub._put, event)
            except RuntimeError:  # the loop is closed: the stream is gone
                self.unsubscribe(sub)

    def close(self) -> None:
        """End every stream (server shutdown)."""
        with self._lock:
            self._closed = True
            subs = [s for group in self._subs.values() for s in group]
            self._subs.clear()
            self._owned.clear()
        for sub in subs:
            with contextlib.suppress(RuntimeError):
                sub.loop.call_soon_threadsafe(sub._put, CLOSED)
