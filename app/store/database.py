"""The database: one SQLAlchemy engine, SQLite made durable, Alembic migrations.

SQLite (see FINDINGS.md): WAL, ``synchronous=FULL`` (a commit survives a power cut),
``busy_timeout``, ``foreign_keys=ON`` on every connection, and SQLAlchemy owns ``BEGIN``:
the driver's own transaction handling is switched off and a ``begin`` listener emits ``BEGIN``,
or ``BEGIN IMMEDIATE`` for connections made by :attr:`Database.writer`, so that a writing
transaction takes the write lock up front and never fails half-way with "database is locked".
The main file is never memory-mapped (``mmap_size=0``). Once a store uses a SQLite file, its
three files are watched (:mod:`app.store.files`): checked before every transaction and commit,
and never created again by a new connection.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import uuid
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import create_engine, event, exc, inspect
from sqlalchemy.engine import URL, Connection, Engine, make_url

from app.store.between import ServingClaim, TurnLock, turn_file
from app.store.errors import IncompatibleDatabase, StorageUnavailable, StoreError
from app.store.files import DatabaseFiles

DEFAULT_URL = "sqlite:///./data/sparc.db"
MIGRATIONS_DIR = Path(__file__).resolve().parents[2] / "migrations"
BUSY_TIMEOUT_MS = 10_000


def utcnow() -> datetime:
    """Now, as an aware UTC datetime."""
    return datetime.now(UTC)


def new_id() -> str:
    """A fresh id for a session (uuid4, hex)."""
    return uuid.uuid4().hex


def alembic_config(url: str | None = None) -> Config:
    """Alembic's configuration, built in code (``alembic.ini`` at the top level mirrors it)."""
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    if url is not None:
        cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return cfg


def head_revision() -> str | None:
    """The newest migration this code knows."""
    return ScriptDirectory.from_config(alembic_config()).get_current_head()


def _describe(url: URL) -> str:
    return url.render_as_string(hide_password=True)


@contextlib.contextmanager
def translate_errors(what: str) -> Iterator[None]:
    """Turn driver errors a user can act on (disk full, read-only, not a database) into StoreError."""
    try:
        yield
    except exc.DBAPIError as err:
        raise storage_error(err, what) from err


def storage_error(err: exc.DBAPIError, what: str) -> StoreError:
    """A StoreError with a clear message for a driver error."""
    text = str(err.orig) if err.orig is not None else str(err)
    low = text.lower()
    if "not a database" in low or "file is encrypted" in low:
        return IncompatibleDatabase(f"{what}: the file is not a SPARC Studio database ({text})")
    if "full" in low and ("disk" in low or "database" in low):
        return StorageUnavailable(f"{what}: the disk or database is full; nothing was written ({text})")
    if "readonly" in low or "read-only" in low or "read only" in low:
        return StorageUnavailable(f"{what}: the database is read-only; nothing was written ({text})")
    if "unable to open" in low:
        return StorageUnavailable(f"{what}: cannot open the database file ({text})")
    if isinstance(err, exc.OperationalError | exc.InterfaceError):
        return StorageUnavailable(f"{what}: the database failed; nothing was written ({text.strip()})")
    if isinstance(err, exc.IntegrityError):
        return StoreError(f"{what}: the data breaks a constraint ({text.strip()})")
    return StoreError(f"{what}: {text.strip()}")


def _install_sqlite_listeners(engine: Engine, files: DatabaseFiles | None) -> None:
    if files is not None:

        @event.listens_for(engine, "do_connect")
        def _existing_file_only(
            _dialect: Any, _record: Any, cargs: list[Any], cparams: dict[str, Any]
        ) -> None:
            # Once watched, a new connection opens the file that is there, never a new empty one.
            if files.watched:
                cargs[:1] = [files.open_uri]
                cparams["uri"] = True

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: sqlite3.Connection, _record: Any) -> None:
        # Let SQLAlchemy emit BEGIN itself (the driver's implicit transactions are unreliable).
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        try:
            cursor.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
            cursor.execute("PRAGMA foreign_keys = ON")
            cursor.execute("PRAGMA synchronous = FULL")
            cursor.execute("PRAGMA journal_mode = WAL")
            cursor.execute("PRAGMA mmap_size = 0")  # a mapped file changed under us would be a SIGBUS
        finally:
            cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Connection) -> None:
        if files is not None:
            files.check()  # the files deleted, replaced or read-only: 503 before touching them
        mode = conn.get_execution_options().get("sqlite_begin", "DEFERRED")
        sql = "BEGIN IMMEDIATE" if mode == "IMMEDIATE" else "BEGIN"
        # On the driver's connection: every decision begins a transaction, and SQLAlchemy's own
        # execution of the statement cost about 25 µs of it (``docs/scaling.md``). An error is
        # raised as SQLAlchemy would raise it, so ``translate_errors`` tells it as any other.
        try:
            conn.connection.driver_connection.execute(sql)  # type: ignore[union-attr]
        except sqlite3.Error as err:
            raise exc.DBAPIError.instance(sql, (), err, sqlite3.Error, dialect=conn.dialect) from err


class Database:
    """A database reached through one SQLAlchemy engine (made by :func:`open_database`)."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self.url = engine.url
        #: The engine to write with: on SQLite its transactions start with ``BEGIN IMMEDIATE``.
        self.writer: Engine = engine.execution_options(sqlite_begin="IMMEDIATE")
        self.files = sqlite_files(engine.url)
        """A SQLite file's three files, watched once a store uses them (``None`` for another database)."""

    def check_file(self) -> None:
        """Raise :class:`StorageUnavailable` if the SQLite file, its ``-wal`` or ``-shm`` was
        deleted, replaced or made read-only since first seen (:mod:`app.store.files`).

        An open SQLite connection keeps writing to a deleted file's inode: commits "succeed" and are
        lost at the next start. The store calls this once to begin watching, and the writer before
        every commit, so no decision is acknowledged after a file went away (three ``stat`` and
        three ``access`` calls, a few microseconds).
        """
        if self.files is None:
            return
        if not self.files.watched:
            self.files.watch()
        self.files.check()

    def turns(self) -> TurnLock | None:
        """The lock by which writers of several processes take turns on this SQLite file
        (``app/store/between.py``); ``None`` for another database, whose own locks queue them."""
        return None if self.files is None or not TurnLock.available else TurnLock(turn_file(self.files.path))

    def claim_serving(self, *, shared: bool) -> ServingClaim | None:
        """Claim this SQLite file for a server process (``app/store/between.py``): exclusive
        without leases, ``shared`` with them; raises :class:`StoreError` when another server's
        claim forbids it. ``None`` for another database (leases alone share it)."""
        if self.files is None:
            return None
        claim = ServingClaim(self.files.path)
        claim.take(shared=shared)
        return claim

    @property
    def is_sqlite(self) -> bool:
        """True for a SQLite database."""
        return self.engine.dialect.name == "sqlite"

    def __repr__(self) -> str:
        return f"Database({_describe(self.url)!r})"

    # -- migrations --------------------------------------------------------------------------

    def current_revision(self) -> str | None:
        """The schema revision the database is at (``None``: empty, never migrated)."""
        with translate_errors(f"reading {_describe(self.url)}"), self.engine.connect() as conn:
            if not inspect(conn).has_table("alembic_version"):
                if self.is_sqlite:
                    # A file that is not SQLite fails here already; an empty file is fine.
                    conn.exec_driver_sql("SELECT count(*) FROM sqlite_master").scalar()
                return None
            return MigrationContext.configure(conn).get_current_revision()

    def check_compatible(self) -> None:
        """Raise :class:`IncompatibleDatabase` unless this code can use the database."""
        current = self.current_revision()
        if current is None:
            return
        script = ScriptDirectory.from_config(alembic_config())
        known = {rev.revision for rev in script.walk_revisions()}
        if current not in known:
            raise IncompatibleDatabase(
                f"the database {_describe(self.url)} is at schema revision {current!r}, newer than "
                f"this version of SPARC Studio knows (head {script.get_current_head()!r}); "
                "upgrade SPARC Studio or use another database"
            )

    def is_up_to_date(self) -> bool:
        """True when the database is at the code's head revision."""
        return self.current_revision() == head_revision()

    def upgrade(self, revision: str = "head") -> None:
        """Apply the migrations up to ``revision`` (idempotent); the data is kept."""
        self.check_compatible()
        with translate_errors(f"migrating {_describe(self.url)}"), self.writer.connect() as conn:
            # Foreign keys must be off *outside* a transaction, or SQLite ignores the pragma and
            # a batch operation (copy, drop, rename) cascades deletes into child tables.
            if self.is_sqlite:
                conn.connection.driver_connection.execute("PRAGMA foreign_keys = OFF")  # type: ignore[union-attr]
            try:
                cfg = alembic_config()
                cfg.attributes["connection"] = conn
                command.upgrade(cfg, revision)
                if self.is_sqlite:
                    problems = conn.exec_driver_sql("PRAGMA foreign_key_check").fetchall()
                    conn.commit()
                    if problems:
                        raise StoreError(f"migration left broken foreign keys: {problems[:5]}")
            finally:
                if self.is_sqlite:
                    conn.rollback()
                    conn.connection.driver_connection.execute("PRAGMA foreign_keys = ON")  # type: ignore[union-attr]

    def integrity_check(self) -> str:
        """SQLite's ``PRAGMA integrity_check`` (``"ok"`` when sound); ``"ok"`` elsewhere."""
        if not self.is_sqlite:
            return "ok"
        with self.engine.connect() as conn:
            rows = conn.exec_driver_sql("PRAGMA integrity_check").fetchall()
        return "\n".join(str(r[0]) for r in rows)

    def dispose(self) -> None:
        """Close every pooled connection, and the one that keeps the files (:mod:`app.store.files`)."""
        self.engine.dispose()
        if self.files is not None:
            self.files.close()


def sqlite_files(url: URL) -> DatabaseFiles | None:
    """The files of a SQLite database at a path (``None`` for memory, a ``file:`` URI or a server)."""
    database = url.database or ""
    if url.get_backend_name() != "sqlite" or database in ("", ":memory:") or database.startswith("file:"):
        return None
    return DatabaseFiles(os.path.expanduser(database))


def open_database(url: str = DEFAULT_URL, **engine_kwargs: Any) -> Database:
    """An engine for ``url``; for a SQLite file, its folder is created and it is made durable."""
    try:
        parsed = make_url(url)
    except exc.ArgumentError as err:
        raise StoreError(f"not a database URL: {url!r}") from err
    if parsed.get_backend_name() == "sqlite":
        database = parsed.database or ""
        if database and database != ":memory:" and not database.startswith("file:"):
            folder = Path(database).expanduser().parent
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise StoreError(f"cannot create the folder {str(folder)!r} for the database: {err}") from err
            if Path(database).is_dir():
                raise StoreError(f"{database!r} is a folder, not a database file")
            orphans = DatabaseFiles(os.path.expanduser(database)).orphans()
            if orphans:
                raise StoreError(
                    f"the database file {database!r} is missing, but its {' and '.join(orphans)} are "
                    "there: it was deleted. Put it back (from a backup); to begin a new, empty database "
                    "there instead, remove those files first"
                )
    try:
        engine = create_engine(parsed, **engine_kwargs)
    except (exc.ArgumentError, exc.NoSuchModuleError) as err:
        raise StoreError(f"cannot use database URL {_describe(parsed)!r}: {err}") from err
    db = Database(engine)
    if engine.dialect.name == "sqlite":
        _install_sqlite_listeners(engine, db.files)
    return db
