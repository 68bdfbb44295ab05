"""A SQLite database's three files while a store uses them (``app/store/files.py``).

Findings 5 and 14 of the hardening issue: with the ``-wal`` deleted, 3,396 decisions were answered
200 and 91 acknowledged steps were gone after a SIGKILL; a deleted database came back empty at the
next connection. Here the files are deleted for real, and what a restart would find is read from
the database file alone (a copy of it, as a new process with no ``-wal`` would open it).
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from app.domain import SessionSpec
from app.engine import StepRecord, run
from app.learner import make_learner
from app.sim import ChildEnv
from app.store import Store, open_database
from app.store.errors import StorageUnavailable
from app.supervisor import ScriptedSupervisor


def _records(n: int) -> list[StepRecord]:
    return run(ChildEnv("high"), make_learner("random", seed=1), ScriptedSupervisor(0.6, 0.6), n, 1)


def _store(path: Path) -> Store:
    db = open_database(f"sqlite:///{path}")
    db.upgrade()
    return Store(db)


def _steps_in_the_file_alone(path: Path, tmp_path: Path) -> int:
    """The steps a process started after a crash would find, with only the database file left."""
    alone = tmp_path / "restart" / "sparc.db"
    alone.parent.mkdir()
    shutil.copyfile(path, alone)
    conn = sqlite3.connect(alone)
    try:
        return int(conn.execute("SELECT count(*) FROM steps").fetchone()[0])
    finally:
        conn.close()


def test_a_deleted_wal_loses_no_acknowledged_step_and_refuses_the_next(tmp_path: Path) -> None:
    path = tmp_path / "sparc.db"
    store = _store(path)
    try:
        info = store.create_session(SessionSpec(name="wal", learner="random"))
        records = _records(40)
        for record in records[:30]:
            store.append_step(info.id, record)
        wal = Path(f"{path}-wal")
        assert wal.exists() and wal.stat().st_size > 0  # the acknowledged steps are in the WAL
        wal.unlink()
        with pytest.raises(StorageUnavailable, match="-wal"):
            store.append_step(info.id, records[30])
        with pytest.raises(StorageUnavailable):  # and every write after it, until a restart
            store.append_step(info.id, records[30])
        assert _steps_in_the_file_alone(path, tmp_path) == 30  # every acknowledged step, none more
    finally:
        store.close()


def test_a_deleted_database_is_not_recreated_empty(tmp_path: Path) -> None:
    path = tmp_path / "sparc.db"
    store = _store(path)
    try:
        info = store.create_session(SessionSpec(name="gone", learner="random"))
        store.append_step(info.id, _records(1)[0])
        path.unlink()
        with pytest.raises(StorageUnavailable, match="deleted"):
            store.create_session(SessionSpec(name="after", learner="random"))
        with pytest.raises(StorageUnavailable):
            store.get_session(info.id)
        assert not path.exists()  # no new, empty database in its place
    finally:
        store.close()


def _make_read_only(path: Path) -> Callable[[], None]:
    """Make the file unwritable for this process (``chmod``; for root, who writes through that,
    ``chattr +i``); returns how to undo it."""
    path.chmod(0o444)
    if not os.access(path, os.W_OK):
        return lambda: path.chmod(0o644)
    path.chmod(0o644)
    chattr = shutil.which("chattr")
    if chattr is None or subprocess.run([chattr, "+i", str(path)], capture_output=True).returncode:
        pytest.skip("cannot make a file read-only for this user here (root without chattr +i)")
    return lambda: subprocess.run([str(chattr), "-i", str(path)], check=True)


def test_a_read_only_database_refuses_writes_and_recovers(tmp_path: Path) -> None:
    path = tmp_path / "sparc.db"
    store = _store(path)
    try:
        info = store.create_session(SessionSpec(name="ro", learner="random"))
        records = _records(2)
        store.append_step(info.id, records[0])
        undo = _make_read_only(path)
        try:
            with pytest.raises(StorageUnavailable, match="read-only"):
                store.append_step(info.id, records[1])
        finally:
            undo()
        assert store.append_step(info.id, records[1]).step_count == 2  # writable again: it goes on
    finally:
        store.close()
