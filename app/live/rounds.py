"""The learner's deferred rounds: run after a decision's response, off its critical path, when idle.

A decision's response waits only for what the next proposal needs (``docs/scaling.md``): the
surprise updates run before the next proposal (unless the tree makes it: then they wait too);
what the decision owes runs here once the next proposal is made and committed. If the next
decision comes first, :meth:`~app.engine.Interaction.decide` runs the owed round itself before
anything else: the order of updates is the same either way (a pure function of the log), so resume
stays bit-exact and a proposal is at most one regular round behind.

The owed rounds run on a thread of their own, the :class:`Settler`, and only while no decision is
queued or running on the live workers (or once one has waited ``patience_s``): a decision never
queues behind another session's catch-up, nor shares the interpreter with one it could have
waited out. Work that waits is bounded: at most one decision's worth per session, which that
session's next decision runs first if it is still owed.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future
from typing import Any, Protocol, TypeVar

from app.engine import Interaction

log = logging.getLogger(__name__)
T = TypeVar("T")

#: The longest an owed round waits for the live workers to be idle before it runs anyway (s).
PATIENCE_S = 0.05


class HasInteraction(Protocol):
    """A live session (anything with its lock and its interaction)."""

    @property
    def lock(self) -> contextlib.AbstractContextManager[object]: ...

    @property
    def interaction(self) -> Interaction: ...


def settle(live: HasInteraction) -> int:
    """Run the updates the session's last decision owes (under its lock); how many ran."""
    try:
        with live.lock:
            return live.interaction.settle()
    except Exception:  # a broken learner must not take the thread down; the next decision retries
        log.exception("deferred learning round failed")
        return 0


class Settler:
    """A thread that runs sessions' owed rounds while the live workers are idle.

    The live service queues its workers' jobs through :meth:`submit`, which counts each from the
    moment it is queued until it ends; :meth:`later` queues a session whose decision owes a round.
    """

    def __init__(self, *, patience_s: float = PATIENCE_S, name: str = "sparc-settle") -> None:
        self.patience_s = patience_s
        self._queue: queue.SimpleQueue[HasInteraction | None] = queue.SimpleQueue()  # None: stop
        self._idle = threading.Condition()
        self._jobs = 0
        """Live workers' jobs queued or running (guarded by ``_idle``)."""
        self._queued: set[int] = set()
        """The sessions in the queue (by identity; guarded by ``_idle``): each is queued once, so a
        server that is never idle holds at most one entry per live session."""
        self._closed = False
        self.settled = 0
        """Owed rounds this thread ran (for tests and benchmarks)."""
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, workers: Executor, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> Future[T]:
        """Queue ``fn`` on the live workers, counted as their job from now until it ends."""
        with self._idle:
            self._jobs += 1
        try:
            future = workers.submit(fn, *args, **kwargs)
        except BaseException:
            self._end_job()
            raise
        future.add_done_callback(self._end_job)
        return future

    @contextlib.contextmanager
    def working(self) -> Iterator[None]:
        """Count a decision run outside the live workers (in the event loop's thread) as their job."""
        with self._idle:
            self._jobs += 1
        try:
            yield
        finally:
            self._end_job()

    def _end_job(self, _done: object = None) -> None:
        with self._idle:
            self._jobs -= 1
            if not self._jobs:
                self._idle.notify()

    def later(self, live: HasInteraction) -> None:
        """Run the session's owed round (if any) when the workers are idle; after the next proposal."""
        if not live.interaction.owes or self._closed:
            return
        with self._idle:
            if id(live) in self._queued:
                return  # its turn will settle whatever it owes by then
            self._queued.add(id(live))
        self._queue.put(live)

    @property
    def waiting(self) -> int:
        """Entries in the queue of owed rounds, not yet taken up."""
        return self._queue.qsize()

    def close(self) -> None:
        """Stop the thread; rounds still queued are left to the sessions' next decisions."""
        self._closed = True
        self._queue.put(None)
        with self._idle:
            self._idle.notify()
        self._thread.join()

    def _run(self) -> None:
        while True:
            live = self._queue.get()
            if live is None or self._closed:
                return
            with self._idle:
                self._queued.discard(id(live))  # owed again from now on: queued again
                self._idle.wait_for(lambda: not self._jobs or self._closed, timeout=self.patience_s)
            if self._closed:
                return
            self.settled += settle(live) > 0
