"""Storage fixtures: a fresh, migrated database on SQLite (a real file) and on PostgreSQL.

The PostgreSQL parameter runs on the server at 127.0.0.1:5432, database ``test``, in a schema
of its own per test (dropped afterwards); it skips when the server is unreachable, unless
``REQUIRE_POSTGRES=1`` makes that a failure.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from app.store import Database, Store, open_database
from tests.conftest import required

PG_HOST = os.environ.get("SPARC_TEST_PG_HOST", "127.0.0.1:5432")
PG_USERS = ("postgres", "root")


def _postgres_base() -> str | None:
    """A reachable server URL (without schema), or None."""
    try:
        import psycopg
    except ImportError:  # pragma: no cover - psycopg is a dependency
        return None
    for user in PG_USERS:
        url = f"postgresql://{user}@{PG_HOST}/test"
        try:
            with psycopg.connect(url, connect_timeout=3):
                return f"postgresql+psycopg://{user}@{PG_HOST}/test"
        except psycopg.Error:
            continue
    return None


_PG_BASE: list[str | None] = []


def postgres_base() -> str:
    """The server URL, or skip (fail under REQUIRE_POSTGRES=1)."""
    if not _PG_BASE:
        _PG_BASE.append(_postgres_base())
    base = _PG_BASE[0]
    if base is None:
        message = f"PostgreSQL is not reachable at {PG_HOST} (database 'test', users {PG_USERS})"
        if required("postgres"):
            pytest.fail(message + " and REQUIRE_POSTGRES=1")
        pytest.skip(message)
    return base


@pytest.fixture
def pg_schema_url() -> Iterator[str]:
    """A URL whose search_path is a fresh schema, dropped after the test."""
    import psycopg

    base = postgres_base()
    schema = f"t_{uuid.uuid4().hex[:12]}"
    raw = base.replace("postgresql+psycopg://", "postgresql://")
    with psycopg.connect(raw, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{schema}"')
    try:
        yield f"{base}?options=-csearch_path%3D{schema}"
    finally:
        with psycopg.connect(raw, autocommit=True) as conn:
            conn.execute(f'DROP SCHEMA "{schema}" CASCADE')


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """An empty database's URL on each backend."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'data' / 'sparc.db'}"
    return str(request.getfixturevalue("pg_schema_url"))


@pytest.fixture
def empty_database(database_url: str) -> Iterator[Database]:
    """An empty (never migrated) database."""
    db = open_database(database_url)
    try:
        yield db
    finally:
        db.dispose()


@pytest.fixture
def database(empty_database: Database) -> Database:
    """A database migrated to head."""
    empty_database.upgrade()
    return empty_database


@pytest.fixture
def store(database: Database) -> Iterator[Store]:
    """The writer on a fresh database, closed after the test (its writer holds a connection of
    its own: left open, each test's stayed with PostgreSQL until the run hit its client limit)."""
    store = Store(database)
    try:
        yield store
    finally:
        store.close()


@pytest.fixture
def sqlite_db(tmp_path: Path) -> Iterator[Database]:
    """A migrated SQLite file (for the SQLite-only facts: pragmas, files, integrity)."""
    db = open_database(f"sqlite:///{tmp_path / 'sparc.db'}")
    db.upgrade()
    try:
        yield db
    finally:
        db.dispose()
