"""The database: SQLite made durable, migrations to head, nothing but the models' schema."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect

from app.store import Database, IncompatibleDatabase, StoreError, open_database
from app.store.database import head_revision
from app.store.models import Base


def test_upgrade_empty_database_to_head_matches_the_models(empty_database: Database) -> None:
    assert empty_database.current_revision() is None
    empty_database.upgrade()
    assert empty_database.current_revision() == head_revision()
    with empty_database.engine.connect() as conn:
        context = MigrationContext.configure(
            conn, opts={"compare_type": True, "compare_server_default": True, "render_as_batch": True}
        )
        assert compare_metadata(context, Base.metadata) == []
        tables = set(inspect(conn).get_table_names())
    assert {"sessions", "steps", "checkpoints", "alembic_version"} <= tables


def test_upgrade_is_idempotent(database: Database) -> None:
    database.upgrade()
    assert database.is_up_to_date()


def test_sqlite_connections_are_durable(sqlite_db: Database) -> None:
    with sqlite_db.engine.connect() as conn:
        pragma = {
            name: conn.exec_driver_sql(f"PRAGMA {name}").scalar()
            for name in ("journal_mode", "synchronous", "foreign_keys", "busy_timeout")
        }
    assert pragma["journal_mode"] == "wal"
    assert pragma["synchronous"] == 2  # FULL
    assert pragma["foreign_keys"] == 1
    assert pragma["busy_timeout"] >= 1000


def test_foreign_keys_are_back_on_after_upgrade(sqlite_db: Database) -> None:
    sqlite_db.upgrade()
    with sqlite_db.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1


def test_writer_begins_immediate(sqlite_db: Database) -> None:
    statements: list[str] = []
    from sqlalchemy import event

    @event.listens_for(sqlite_db.engine, "before_cursor_execute")
    def _log(conn, cursor, statement, *args):  # type: ignore[no-untyped-def]
        statements.append(statement)

    with sqlite_db.writer.connect() as conn, conn.begin():
        conn.exec_driver_sql("SELECT 1")
    with sqlite_db.engine.connect() as conn, conn.begin():
        conn.exec_driver_sql("SELECT 1")
    assert statements == ["BEGIN IMMEDIATE", "SELECT 1", "BEGIN", "SELECT 1"]


def test_parent_folder_is_created(tmp_path: Path) -> None:
    db = open_database(f"sqlite:///{tmp_path / 'a' / 'b' / 'sparc.db'}")
    db.upgrade()
    db.dispose()
    assert (tmp_path / "a" / "b" / "sparc.db").is_file()


def test_integrity_check_is_ok(sqlite_db: Database) -> None:
    assert sqlite_db.integrity_check() == "ok"


def test_bad_url_is_a_store_error() -> None:
    with pytest.raises(StoreError, match="URL"):
        open_database("not a url")


def test_unknown_revision_is_incompatible(database: Database) -> None:
    with database.engine.begin() as conn:
        conn.exec_driver_sql("UPDATE alembic_version SET version_num = '9999_from_the_future'")
    with pytest.raises(IncompatibleDatabase, match="newer than this version"):
        database.check_compatible()
    with pytest.raises(IncompatibleDatabase):
        database.upgrade()
    assert database.current_revision() == "9999_from_the_future"
