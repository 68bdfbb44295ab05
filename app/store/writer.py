"""The one writer: a thread that owns every write and commits what has queued up in one transaction.

Callers hand a job (a function of a connection) to :meth:`Writer.submit` and wait on its future
(:meth:`Writer.run` does both). The thread takes the first job, drains whatever else has queued
meanwhile and runs them all in one transaction: one commit, one fsync, for as many decisions as
arrived together (a group commit, as datasette's write thread does it). A future resolves only
after the commit, so an acknowledged write is durable. Every write of the process goes this way,
so there is one connection that writes and one transaction at a time, in the order they came.

**Several processes on one SQLite file** (leases on, ``docs/scaling.md``): each transaction is
also held inside the file's turn lock (``app/store/between.py``), so the processes' writers queue
in the kernel instead of sleeping in SQLite's busy handler.

No savepoint per job (they cost about a quarter of an append): when a job of a group fails, or
the group's commit does, the whole transaction is rolled back and every job of the group is run
again in a transaction of its own, in the same order. So one bad job fails alone and raises in
its caller, and never takes another's decision with it; a commit that fails by itself (a lost
disk) fails each job. A job may therefore run twice: it must only touch the connection it is
given (every job of the store is a pure function of its arguments and the database).
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from typing import Any, TypeVar

from sqlalchemy.engine import Connection, Engine

from app.store.between import TurnLock
from app.store.database import translate_errors
from app.store.errors import StoreError

log = logging.getLogger(__name__)
T = TypeVar("T")

#: At most this many jobs share a transaction (a bound on how long one commit holds the others).
MAX_BATCH = 256


@dataclass(slots=True)
class _Job:
    run: Callable[[Connection], Any]
    what: str
    future: Future[Any] = field(default_factory=Future)


_STOP = object()


class Writer:
    """The one writer of a database: a thread that commits queued writes in groups; one
    transaction at a time, each caller's writes in order."""

    def __init__(
        self,
        engine: Engine,
        *,
        name: str = "sparc-writer",
        before_commit: Callable[[], None] | None = None,
        turns: TurnLock | None = None,
    ) -> None:
        self._engine = engine
        self._before_commit = before_commit
        """Called inside each transaction just before its commit; raising rolls the batch back."""
        self._turns: AbstractContextManager[object] = turns if turns is not None else nullcontext()
        """Held around each transaction: with other processes on one SQLite file, their turn to
        write (``app/store/between.py``); else nothing."""
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._closed = False
        self._lock = threading.Lock()
        """Guards ``_closed``, so that no job is queued after the thread was told to stop."""
        self._conn: Connection | None = None
        self._pool: object = None
        """The writer's own connection, kept between transactions (a checkout and the pool's reset
        rollback per transaction cost more than the transaction's statements); dropped on an error."""
        self.batches = 0
        """Transactions committed (for tests and benchmarks: how many writes shared a commit)."""
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, run: Callable[[Connection], T], what: str) -> Future[T]:
        """Queue ``run(connection)``; the future holds its result once committed."""
        job = _Job(run, what)
        with self._lock:
            if self._closed:
                raise StoreError(f"{what}: the store is closed")
            self._queue.put(job)
        return job.future

    def run(self, run: Callable[[Connection], T], what: str) -> T:
        """Commit ``run(connection)`` on the writer's thread and wait; its result or its error."""
        return self.submit(run, what).result()

    def close(self) -> None:
        """Finish what is queued, then stop the thread (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._queue.put(_STOP)
        self._thread.join()
        if isinstance(self._turns, TurnLock):
            self._turns.close()

    # -- the thread ----------------------------------------------------------------------------

    def _loop(self) -> None:
        try:
            self._drain()
        finally:
            self._drop()

    def _drain(self) -> None:
        while True:
            first = self._queue.get()
            if first is _STOP:
                return
            batch, stop = [first], False
            while len(batch) < MAX_BATCH:
                try:
                    job = self._queue.get_nowait()
                except queue.Empty:
                    break
                if job is _STOP:
                    stop = True
                    break
                batch.append(job)
            self._commit(batch)
            if stop:
                return

    def _commit(self, batch: list[_Job]) -> None:
        if len(batch) == 1:
            self._alone(batch[0])
            return
        try:
            with self._turns, translate_errors(batch[0].what):
                conn = self._connection()
                with conn.begin():
                    results = [job.run(conn) for job in batch]
                    if self._before_commit is not None:
                        self._before_commit()
        except BaseException as exc:
            # Rolled back whole: each job again on its own, so a bad one fails alone.
            self._drop()
            log.debug("a group of %d writes failed (%s): each again alone", len(batch), exc)
            for job in batch:
                self._alone(job)
            return
        self.batches += 1
        for job, result in zip(batch, results, strict=True):
            _settle(job.future, result, None)

    def _alone(self, job: _Job) -> None:
        """One job in its own transaction; its future gets the result once committed, or the error."""
        try:
            with self._turns, translate_errors(job.what):
                conn = self._connection()
                with conn.begin():
                    result = job.run(conn)
                    if self._before_commit is not None:
                        self._before_commit()
        except BaseException as exc:  # the job or its commit failed: nothing of it was written
            self._drop()
            _settle(job.future, None, exc)
            return
        self.batches += 1
        _settle(job.future, result, None)

    def _connection(self) -> Connection:
        if self._conn is not None and self._pool is not self._engine.pool:
            self._drop()  # the engine was disposed (its pool replaced): use the new pool's connections
        if self._conn is None:
            self._conn = self._engine.connect()
            self._pool = self._engine.pool
        return self._conn

    def _drop(self) -> None:
        """Close the connection (after an error it may be broken; the next transaction opens one)."""
        conn, self._conn = self._conn, None
        if conn is not None:
            try:
                conn.close()
            except Exception:  # a broken connection may fail to close: it is gone either way
                log.debug("closing the writer's connection failed", exc_info=True)


def _settle(future: Future[Any], result: Any, error: BaseException | None) -> None:
    if future.set_running_or_notify_cancel():
        if error is None:
            future.set_result(result)
        else:
            future.set_exception(error)
