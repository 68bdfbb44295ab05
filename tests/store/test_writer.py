"""The one writer thread: batches, a failing job alone, a failing commit for all, close."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from sqlalchemy import Column, Integer, MetaData, String, Table, event, insert, select
from sqlalchemy.engine import Connection

from app.store import Database, StoreError
from app.store.writer import Writer

_META = MetaData()
_ITEMS = Table("items", _META, Column("id", Integer, primary_key=True), Column("text", String(20)))


@pytest.fixture
def writer(database: Database) -> Iterator[Writer]:
    _META.create_all(database.engine)
    w = Writer(database.writer)
    yield w
    w.close()
    _META.drop_all(database.engine)


def put(i: int, text: str = "x"):  # type: ignore[no-untyped-def]
    def job(conn: Connection) -> int:
        conn.execute(insert(_ITEMS).values(id=i, text=text))
        return i

    return job


def stored(database: Database) -> list[int]:
    with database.engine.connect() as conn:
        return [r[0] for r in conn.execute(select(_ITEMS.c.id).order_by(_ITEMS.c.id))]


@contextmanager
def held_commit(database: Database) -> Iterator[tuple[threading.Event, threading.Event]]:
    """Commits wait for ``release``; ``begun`` is set once the first of them has started: what
    is submitted in between queues up behind it, whatever the machine's speed."""
    begun, release = threading.Event(), threading.Event()

    def hold(conn: object) -> None:
        begun.set()
        release.wait(30)

    event.listen(database.engine, "commit", hold)
    try:
        yield begun, release
    finally:
        release.set()
        event.remove(database.engine, "commit", hold)


def test_a_write_returns_once_committed(writer: Writer, database: Database) -> None:
    assert writer.run(put(1), "one") == 1
    assert stored(database) == [1]  # visible to another connection: committed


def test_writes_queued_during_a_commit_share_the_next_one(writer: Writer, database: Database) -> None:
    with held_commit(database) as (begun, release):
        first = writer.submit(put(0), "first")
        assert begun.wait(10)  # the writer is committing job 0; these queue up meanwhile
        rest = [writer.submit(put(i), f"job {i}") for i in range(1, 21)]
        release.set()
        assert [f.result() for f in [first, *rest]] == list(range(21))
    assert stored(database) == list(range(21))
    assert writer.batches == 2  # job 0 alone, then the twenty together: two fsyncs, not 21


def test_a_failing_job_in_a_batch_fails_alone(writer: Writer, database: Database) -> None:
    with held_commit(database) as (begun, release):
        writer.submit(put(0), "first")
        assert begun.wait(10)  # the next three queue up and go in one batch
        ok = writer.submit(put(1), "ok")
        clash = writer.submit(put(1, "again"), "the same id again")  # violates the primary key
        later = writer.submit(put(2), "later")
        release.set()
        assert ok.result() == 1 and later.result() == 2
        with pytest.raises(StoreError, match="the same id again"):
            clash.result()
    assert stored(database) == [0, 1, 2]


def test_a_failing_commit_fails_every_job_of_its_batch(writer: Writer, database: Database) -> None:
    def refuse(conn: object) -> None:
        raise RuntimeError("the disk is gone")

    event.listen(database.engine, "commit", refuse)
    try:
        with pytest.raises(RuntimeError, match="disk is gone"):
            writer.run(put(5), "doomed")
    finally:
        event.remove(database.engine, "commit", refuse)
    assert stored(database) == []
    assert writer.run(put(6), "after") == 6  # the writer goes on


def test_writes_from_many_threads_keep_each_threads_order(writer: Writer, database: Database) -> None:
    order: list[int] = []
    lock = threading.Lock()

    def job(i: int):  # type: ignore[no-untyped-def]
        def run(conn: Connection) -> None:
            conn.execute(insert(_ITEMS).values(id=i, text="t"))
            with lock:
                order.append(i)

        return run

    def thread(base: int) -> None:
        for k in range(25):
            writer.run(job(base + k), "t")

    threads = [threading.Thread(target=thread, args=(b,)) for b in (0, 100, 200, 300)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for base in (0, 100, 200, 300):
        mine = [i for i in order if base <= i < base + 100]
        assert mine == list(range(base, base + 25))
    assert len(stored(database)) == 100


def test_close_finishes_the_queue_then_refuses(database: Database) -> None:
    _META.create_all(database.engine)
    try:
        w = Writer(database.writer)
        futures = [w.submit(put(i), "q") for i in range(10)]
        w.close()
        assert [f.result() for f in futures] == list(range(10))
        with pytest.raises(StoreError, match="closed"):
            w.run(put(11), "late")
        w.close()  # idempotent
        assert stored(database) == list(range(10))
    finally:
        _META.drop_all(database.engine)


def hold(writer: Writer):  # type: ignore[no-untyped-def]
    """Keep the writer busy with job 0 until the returned function is called: what is submitted
    meanwhile queues up and forms one group."""
    started, go = threading.Event(), threading.Event()

    def job(conn: Connection) -> int:
        started.set()
        go.wait(10)
        return put(0)(conn)  # type: ignore[no-any-return]

    future = writer.submit(job, "first")
    assert started.wait(10)

    def release() -> int:
        go.set()
        return future.result()  # type: ignore[no-any-return]

    return release


def test_a_group_whose_commit_fails_once_is_committed_job_by_job(writer: Writer, database: Database) -> None:
    commits: list[int] = []

    def refuse_a_group(conn: object) -> None:
        commits.append(1)
        if len(commits) == 2:  # job 0's commit, then the group's: that one fails
            raise RuntimeError("a passing failure")

    event.listen(database.engine, "commit", refuse_a_group)
    try:
        release = hold(writer)
        group = [writer.submit(put(i), f"job {i}") for i in range(1, 6)]
        assert release() == 0
        assert [f.result() for f in group] == [1, 2, 3, 4, 5]  # none lost with the group
    finally:
        event.remove(database.engine, "commit", refuse_a_group)
    assert len(commits) == 2 + 5 and stored(database) == [0, 1, 2, 3, 4, 5]


def test_a_group_whose_commits_all_fail_fails_every_job(writer: Writer, database: Database) -> None:
    commits: list[int] = []

    def refuse(conn: object) -> None:
        commits.append(1)
        if len(commits) > 1:  # job 0 commits; the group, and then each of its jobs alone, do not
            raise RuntimeError("the disk is gone")

    event.listen(database.engine, "commit", refuse)
    try:
        release = hold(writer)
        group = [writer.submit(put(i), f"job {i}") for i in range(1, 4)]
        assert release() == 0
        for f in group:
            with pytest.raises(RuntimeError, match="disk is gone"):
                f.result()
    finally:
        event.remove(database.engine, "commit", refuse)
    assert len(commits) == 1 + 1 + 3 and stored(database) == [0]


def test_the_jobs_of_a_group_with_a_bad_one_run_again_in_order(writer: Writer, database: Database) -> None:
    runs: list[str] = []

    def job(name: str, i: int):  # type: ignore[no-untyped-def]
        def run(conn: Connection) -> str:
            runs.append(name)
            conn.execute(insert(_ITEMS).values(id=i, text=name))
            return name

        return run

    release = hold(writer)
    futures = [writer.submit(job(n, i), n) for n, i in (("a", 1), ("bad", 1), ("c", 2))]
    assert release() == 0
    assert futures[0].result() == "a" and futures[2].result() == "c"
    with pytest.raises(StoreError, match="bad"):
        futures[1].result()
    assert runs == ["a", "bad", "a", "bad", "c"]  # the group up to its failure, then one by one
    with database.engine.connect() as conn:
        assert {i: t for i, t in conn.execute(select(_ITEMS.c.id, _ITEMS.c.text))} == {0: "x", 1: "a", 2: "c"}


def test_every_write_commits_on_the_writers_thread(writer: Writer, database: Database) -> None:
    def where(i: int):  # type: ignore[no-untyped-def]
        def run(conn: Connection) -> str:
            conn.execute(insert(_ITEMS).values(id=i, text="t"))
            return threading.current_thread().name

        return run

    # An idle writer too: the caller waits, the writer's thread commits (one way for every write).
    assert writer.run(where(1), "run") == "sparc-writer"
    assert writer.submit(where(2), "submit").result() == "sparc-writer"
    assert stored(database) == [1, 2] and writer.batches == 2
