"""The files of a SQLite database, watched while a process uses them (``docs/storage.md``).

A SQLite database in WAL mode is three files: the database itself, its ``-wal`` (the commits not
yet copied into it) and its ``-shm`` (the WAL's index, memory-mapped by every connection). An open
connection keeps writing to a file that was deleted or replaced under it: commits "succeed" and
are gone at the next start. So, once a :class:`DatabaseFiles` is watching (:meth:`~DatabaseFiles.watch`):

- **a keeper connection** stays open, so that SQLite itself never deletes the ``-wal`` and ``-shm``
  (it does when its last connection closes) and their identity (device, inode) is theirs for as
  long as the process runs;
- **before every transaction and every commit**, :meth:`~DatabaseFiles.check` looks at the three
  files: each must be there, the same file as when watching began, and writable. Otherwise it
  raises :class:`StorageUnavailable` (503), and goes on raising it until the process restarts;
- **a lost ``-wal`` or ``-shm``**: what the connections still hold of the WAL (every acknowledged
  commit) is first copied into the database file through the keeper (a checkpoint: the database
  file is written and fsynced), so that no acknowledged decision is lost with it;
- **no new connection creates a database** (:attr:`~DatabaseFiles.open_uri`: ``mode=rw``): a
  deleted database stays missing (503, and says so) instead of coming back empty.

What it cannot do: SQLite maps the ``-shm`` into memory, and a write to a mapped page of a file
made immutable (``chattr +i``) or truncated under it is a SIGBUS, which kills the process. The
checks make the window small (they refuse a transaction once a file is read-only) but cannot close
it; the database's files must not be made read-only while a server uses them.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import threading
from typing import NoReturn
from urllib.parse import quote

from app.store.errors import StorageUnavailable

#: SQLite's companion files of a database in WAL mode.
SUFFIXES = ("", "-wal", "-shm")


class DatabaseFiles:
    """The three files of one SQLite database, and the keeper connection that holds them."""

    def __init__(self, path: str) -> None:
        self.path = os.path.abspath(path)
        self.open_uri = f"file:{quote(self.path)}?mode=rw"
        """What new connections open once watched: the existing file, read-write, never created."""
        self._identities: dict[str, tuple[int, int]] | None = None
        self._keeper: sqlite3.Connection | None = None
        self._lock = threading.Lock()
        self._lost: str | None = None
        """Why nothing more is stored (set once, kept until the process restarts)."""

    @property
    def watched(self) -> bool:
        """True once :meth:`watch` has seen the database (and until :meth:`close`)."""
        return self._identities is not None

    def orphans(self) -> list[str]:
        """The ``-wal`` and ``-shm`` files present without their database (a deleted database)."""
        if os.path.exists(self.path):
            return []
        return [self.path + s for s in SUFFIXES[1:] if os.path.exists(self.path + s)]

    def watch(self) -> None:
        """Begin watching: open the keeper connection and remember which files these are. Nothing
        happens while the database does not exist yet (it is watched from the next call on)."""
        with self._lock:
            if self._identities is not None or not os.path.exists(self.path):
                return
            try:
                keeper = sqlite3.connect(
                    self.open_uri, uri=True, check_same_thread=False, isolation_level=None
                )
                wal = keeper.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
                # A read opens the -wal and maps the -shm; they stay open as long as the keeper.
                keeper.execute("SELECT count(*) FROM sqlite_master").fetchone()
            except sqlite3.Error:
                return  # not a database (yet): the engine's own connections say why
            self._keeper = keeper
            names = SUFFIXES if wal else SUFFIXES[:1]
            identities = {}
            for suffix in names:
                with contextlib.suppress(FileNotFoundError):
                    st = os.stat(self.path + suffix)
                    identities[suffix] = (st.st_dev, st.st_ino)
            self._identities = identities

    def check(self) -> None:
        """Raise :class:`StorageUnavailable` unless every watched file is there, the same, writable."""
        if self._lost is not None:
            raise StorageUnavailable(self._lost)
        identities = self._identities
        if identities is None:
            return
        for suffix, identity in identities.items():
            name = self.path + suffix
            try:
                st = os.stat(name)
            except FileNotFoundError:
                self._lose(suffix, "was deleted")
            if (st.st_dev, st.st_ino) != identity:
                self._lose(suffix, "was replaced")
            if not os.access(name, os.W_OK):  # read-only, or immutable (chattr +i), even for root
                raise StorageUnavailable(
                    f"the database file {name} is read-only; nothing was written (make it writable again)"
                )

    def close(self) -> None:
        """Stop watching and close the keeper (the last connection: SQLite tidies its files up)."""
        with self._lock:
            keeper, self._keeper = self._keeper, None
            self._identities = None
        if keeper is not None:
            with contextlib.suppress(sqlite3.Error):
                keeper.close()

    def _lose(self, suffix: str, how: str) -> NoReturn:
        """Refuse from now on; for a lost ``-wal`` or ``-shm``, first copy the WAL into the database."""
        with self._lock:
            if self._lost is None:
                if suffix == "":
                    self._lost = (
                        f"the database file {self.path} {how} while the server ran; nothing more is "
                        "stored: put it back (or restart on a new one) — what was acknowledged before "
                        "is in it"
                    )
                else:
                    kept = self._checkpoint()
                    self._lost = (
                        f"the database's {suffix} file {self.path}{suffix} {how} while the server ran; "
                        f"{kept}; nothing more is stored until the server restarts"
                    )
        raise StorageUnavailable(self._lost)

    def _checkpoint(self) -> str:
        """Copy what the WAL holds into the database file (through the keeper, which still has the
        WAL open); says how that went."""
        if self._keeper is None:
            return "its commits could not be copied into the database (no connection held it)"
        try:
            busy, frames, copied = self._keeper.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
        except sqlite3.Error as err:
            return f"copying its commits into the database failed ({err})"
        if busy or copied < frames:
            return f"only {copied} of its {frames} pages could be copied into the database"
        return "every commit acknowledged before is copied into the database file"
