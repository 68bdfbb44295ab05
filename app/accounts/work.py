"""Password work, bounded: a few argon2 hashes at once, a short queue, and a refusal beyond it.

Each argon2 check costs 64 MiB and about half a second of a core, on purpose. Run on the server's
shared thread pool, 40 sign-ins at once with random names held 40 threads and 2.3 GB, and a
signed-in person's request waited 15 s behind them. Here every password check or change runs on
:class:`PasswordWork`'s own ``workers`` threads (about one per core); up to ``queue`` more wait
their turn; past that a sign-in is refused at once with :class:`Busy` (429 and ``Retry-After``),
before any hashing. Nothing else waits: no thread of the server is held by a queued sign-in.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import ParamSpec, TypeVar

from app.accounts.throttle import Throttled

P = ParamSpec("P")
T = TypeVar("T")

#: What a refused sign-in is told to wait (seconds): a queue's worth of checks, about.
BUSY_RETRY_AFTER_S = 2


class Busy(Throttled):
    """Every password worker is busy and the queue is full: try again in ``retry_after_s``."""

    def __init__(self, retry_after_s: float = BUSY_RETRY_AFTER_S) -> None:
        super().__init__(retry_after_s, "the server is busy checking other sign-ins")


class PasswordWork:
    """Runs password jobs (each hashes one password at a time) on ``workers`` threads of its own,
    with at most ``queue`` jobs waiting; thread-safe."""

    def __init__(self, *, workers: int = 2, queue: int = 16) -> None:
        if workers < 1 or queue < 0:
            raise ValueError(f"password work needs workers >= 1 and queue >= 0, got {workers}, {queue}")
        self.workers = workers
        self.queue = queue
        self._pool = ThreadPoolExecutor(workers, thread_name_prefix="sparc-password")
        self._lock = threading.Lock()
        self._taken = 0
        """Jobs submitted and not yet finished (waiting or running)."""
        self.running = 0
        """Jobs running now."""
        self.peak = 0
        """The most jobs that ever ran at once (for tests and benchmarks: never above ``workers``)."""
        self.refused = 0
        """Jobs refused with :class:`Busy` so far."""

    @property
    def waiting(self) -> int:
        """Jobs queued, not yet running."""
        with self._lock:
            return self._taken - self.running

    def submit(self, job: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> Future[T]:
        """Queue ``job(*args, **kwargs)``; :class:`Busy` at once when the queue is full."""
        with self._lock:
            if self._taken >= self.workers + self.queue:
                self.refused += 1
                raise Busy()
            self._taken += 1
        try:
            return self._pool.submit(self._run, job, *args, **kwargs)
        except RuntimeError:  # shut down: the server is stopping
            with self._lock:
                self._taken -= 1
            raise Busy() from None

    def run(self, job: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> T:
        """``job(*args, **kwargs)`` on a worker, waited for."""
        return self.submit(job, *args, **kwargs).result()

    def close(self) -> None:
        """Finish the jobs taken, then stop the threads (idempotent)."""
        self._pool.shutdown(wait=True, cancel_futures=False)

    def _run(self, job: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> T:
        with self._lock:
            self.running += 1
            self.peak = max(self.peak, self.running)
        try:
            return job(*args, **kwargs)
        finally:
            with self._lock:
                self.running -= 1
                self._taken -= 1
