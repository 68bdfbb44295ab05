"""Writers of several processes on one SQLite file, taking turns (issue 15, ``docs/scaling.md``).

SQLite lets one connection write at a time: a second process's ``BEGIN IMMEDIATE`` meets the lock
and its busy handler *sleeps* (1, 2, 5, 10 … ms) before trying again, however soon the first
commits. Two server processes on one file (leases on) then spent their time asleep: a transaction
takes about 0.3 ms here, the first retry waits 1 ms. :class:`TurnLock` makes them queue instead:
each writer holds an exclusive ``flock`` on a file beside the database for the whole of its
transaction, so the next one is woken by the kernel the moment the lock is let go, and SQLite's
own lock is always free when ``BEGIN IMMEDIATE`` asks for it.

:class:`ServingClaim` is the other thing several processes on one file agree on: which server
processes serve it. A server without leases holds an exclusive ``flock`` on a second file beside
the database for as long as it runs, servers with leases a shared one; so a second server without
leases on a file another serves (or one with leases beside one without) refuses to start and says
why, instead of both running the same sessions' countdowns.

It only orders the writers; SQLite's lock stays what keeps the file consistent (a writer that does
not take turns, such as a CLI command, still waits in the busy handler and is still correct). Each
transaction still commits with ``synchronous=FULL`` before its decisions are acknowledged. The
kernel lets go of a ``flock`` when its holder's process dies, SIGKILL included, so a killed
server never leaves the others waiting. A process that is *stopped* in the middle of a transaction
(SIGSTOP, a debugger, a paused VM) holds the others' writes until it goes on or dies, as SQLite's
own lock would, but without the busy handler's error after ``BUSY_TIMEOUT_MS``: a bounded wait
(trying without blocking, sleeping in between) cost the two-process closed loop a quarter of its
``sparc`` rate, so the wait blocks (``docs/lab/2026-12-scaling-history.md``, section 3).
"""

from __future__ import annotations

import logging
import os
import threading
from types import TracebackType

from app.store.errors import StoreError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no flock; the busy handler alone orders writers
    fcntl = None  # type: ignore[assignment]

log = logging.getLogger(__name__)


def turn_file(database_file: str) -> str:
    """The lock file's path beside ``database_file`` (SQLite's own are ``-wal``, ``-shm``, ``-journal``)."""
    return f"{database_file}-writers.lock"


class TurnLock:
    """An exclusive ``flock`` on one file, held around each write transaction of this process.

    The process's own writers are already one at a time (the writer's lock); this orders them with
    other processes'. Opened on first use; ``available`` is false where there is no ``flock``.
    """

    available = fcntl is not None

    def __init__(self, path: str) -> None:
        self.path = path
        self._fd: int | None = None
        self._open = threading.Lock()
        self.turns = 0
        """Transactions this process held the lock for (for tests and benchmarks)."""

    def __enter__(self) -> TurnLock:
        fd = self._file()
        if fd is not None and fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX)  # waits, without the GIL, for the other's turn
            self.turns += 1
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if fcntl is not None and self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)

    def _file(self) -> int | None:
        with self._open:
            if self._fd is None and self.available:
                try:
                    self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
                except OSError as exc:  # another user's file, a read-only folder: SQLite alone orders
                    self.available = False
                    log.warning(
                        "cannot open %s (%s): this process's writes wait in SQLite's busy handler "
                        "instead of taking turns with the other processes'",
                        self.path,
                        exc,
                    )
            return self._fd

    def close(self) -> None:
        """Close the file (a later transaction opens it again)."""
        with self._open:
            fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)


def serving_file(database_file: str) -> str:
    """The file beside ``database_file`` whose ``flock`` says which servers serve it."""
    return f"{database_file}-servers.lock"


class ServingClaim:
    """This process's claim to serve one SQLite file: exclusive without leases, shared with them.

    Held from :meth:`take` until the process ends (or :meth:`release`); the kernel lets go of it
    when the process dies, SIGKILL included, so a killed server never blocks the next start.
    """

    def __init__(self, database_file: str) -> None:
        self.database_file = database_file
        self.path = serving_file(database_file)
        self._fd: int | None = None

    def take(self, *, shared: bool) -> None:
        """Claim the file, or raise :class:`StoreError` saying who holds it and what to do."""
        if fcntl is None or self._fd is not None:
            return
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            log.warning("cannot open %s (%s): a second server on this file is not detected", self.path, exc)
            return
        try:
            fcntl.flock(fd, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            if shared:
                raise StoreError(
                    f"another server serves {self.database_file} without leases; stop it, or start "
                    "every server on this file with SPARC_LEASE_S set (docs/scaling.md)"
                ) from None
            raise StoreError(
                f"another server already serves {self.database_file}; two servers on one SQLite "
                "file would both run its sessions' countdowns. Stop the other one, use another "
                "database file, or start every server with SPARC_LEASE_S set to share it "
                "(docs/scaling.md)"
            ) from None
        self._fd = fd

    @property
    def held(self) -> bool:
        """True while this process holds the claim."""
        return self._fd is not None

    def release(self) -> None:
        """Let go of the claim (the process's end does it too)."""
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)
