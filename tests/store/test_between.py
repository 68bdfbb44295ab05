"""Writers of several processes on one SQLite file take turns (``app/store/between.py``): a shared
store's transaction waits for another process's turn, and a killed holder never leaves it waiting."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import textwrap
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from app.domain import SessionSpec
from app.store import Store, open_database
from app.store.between import TurnLock, turn_file
from app.store.database import Database

pytestmark = pytest.mark.skipif(not TurnLock.available, reason="this system has no flock")

#: Another process that takes the turn, says so, and holds it until told (or killed).
HOLDER = textwrap.dedent(
    """
    import sys
    from app.store.between import TurnLock
    with TurnLock(sys.argv[1]):
        print("held", flush=True)
        sys.stdin.readline()
    """
)


@contextmanager
def hold(path: str) -> Iterator[subprocess.Popen[str]]:
    """Another process holding the turn until it is told to let go (a line on its stdin) or killed."""
    with subprocess.Popen(
        [sys.executable, "-c", HOLDER, path], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    ) as proc:
        try:
            assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
            yield proc
        finally:
            proc.kill()
            proc.wait()


def write_in_thread(store: Store, name: str) -> tuple[threading.Thread, list[str]]:
    done: list[str] = []

    def run() -> None:
        done.append(store.create_session(SessionSpec(name=name, learner="random", seed=1)).id)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, done


def test_a_shared_stores_write_waits_for_the_other_processes_turn(sqlite_db: Database) -> None:
    turns = sqlite_db.turns()
    assert turns is not None and turns.path == turn_file(str(sqlite_db.url.database))
    store = Store(sqlite_db, shared=True)
    try:
        with hold(turns.path) as holder:
            thread, done = write_in_thread(store, "waits")
            thread.join(timeout=0.5)
            assert done == [], "the write went ahead during the other process's turn"
            assert holder.stdin is not None
            holder.stdin.write("\n")
            holder.stdin.flush()
            thread.join(timeout=30)
        assert len(done) == 1  # committed once the turn came
        assert store.get_session(done[0]).spec.name == "waits"
    finally:
        store.close()


def test_a_store_alone_on_its_file_takes_no_turns(sqlite_db: Database) -> None:
    turns = sqlite_db.turns()
    assert turns is not None
    store = Store(sqlite_db)  # one process: nothing to take turns with
    try:
        with hold(turns.path):
            thread, done = write_in_thread(store, "alone")
            thread.join(timeout=30)
            assert len(done) == 1
    finally:
        store.close()


def test_a_killed_holder_lets_the_others_write(sqlite_db: Database) -> None:
    turns = sqlite_db.turns()
    assert turns is not None
    store = Store(sqlite_db, shared=True)
    try:
        with hold(turns.path) as holder:
            thread, done = write_in_thread(store, "after a kill")
            thread.join(timeout=0.3)
            assert done == []
            os.kill(holder.pid, signal.SIGKILL)  # the kernel lets go of a dead process's flock
            holder.wait()
            thread.join(timeout=30)
            assert len(done) == 1
    finally:
        store.close()


def test_every_transaction_of_a_shared_store_takes_a_turn(sqlite_db: Database) -> None:
    store = Store(sqlite_db, shared=True)
    try:
        turns = store._writer._turns  # the writer's own lock, counted
        assert isinstance(turns, TurnLock)
        before = turns.turns
        for i in range(5):
            store.create_session(SessionSpec(name=f"s{i}", learner="random", seed=i))
        assert turns.turns - before == 5
    finally:
        store.close()


def test_a_lock_file_it_cannot_open_leaves_the_ordering_to_sqlite(
    sqlite_db: Database, caplog: pytest.LogCaptureFixture
) -> None:
    turns = sqlite_db.turns()
    assert turns is not None
    Path(turns.path).mkdir()  # a directory where the lock file goes: it cannot be opened to write
    store = Store(sqlite_db, shared=True)
    try:
        with caplog.at_level(logging.WARNING, logger="app.store.between"):
            info = store.create_session(SessionSpec(name="still stored", learner="random", seed=1))
        assert store.get_session(info.id).spec.name == "still stored"
        assert "busy handler" in caplog.text
    finally:
        store.close()


@pytest.mark.postgres
def test_postgresql_queues_its_writers_itself(pg_schema_url: str) -> None:
    database = open_database(pg_schema_url)
    try:
        assert database.turns() is None
    finally:
        database.dispose()


def test_two_processes_writing_at_once_lose_nothing(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'sparc.db'}"
    database = open_database(url)
    database.upgrade()
    database.dispose()
    writer = textwrap.dedent(
        """
        import sys
        from app.domain import SessionSpec
        from app.store import Store, open_database
        store = Store(open_database(sys.argv[1]), shared=True)
        ids = [store.create_session(SessionSpec(name=sys.argv[2], learner="random", seed=i)).id
               for i in range(int(sys.argv[3]))]
        print(len(ids), store.commits, flush=True)
        store.close()
        """
    )
    procs = [
        subprocess.Popen([sys.executable, "-c", writer, url, name, "60"], stdout=subprocess.PIPE, text=True)
        for name in ("a", "b")
    ]
    outs = [p.communicate(timeout=120)[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    assert [int(o[0]) for o in outs] == [60, 60]
    store = Store(open_database(url))
    try:
        names = [s.spec.name for s in store.list_sessions()]
        assert sorted(names) == ["a"] * 60 + ["b"] * 60  # every write of both, none lost
    finally:
        store.close()
