"""Alembic environment: SQLite-safe batch migrations with the models' naming convention.

``Database.upgrade()`` hands over its own connection (``config.attributes["connection"]``), with
SQLite's foreign keys already switched off outside any transaction. Run from the ``alembic``
command line, the URL comes from ``SPARC_DATABASE_URL`` or ``alembic.ini``.
"""

from __future__ import annotations

import os

from alembic import context

from app.store.database import DEFAULT_URL, open_database
from app.store.models import Base, UTCDateTime

config = context.config
target_metadata = Base.metadata


def _render_item(type_: str, obj: object, autogen_context: object) -> str | bool:
    # New revisions spell the storage type out instead of importing app.store.models, so that a
    # migration keeps meaning what it meant when the models move on.
    if type_ == "type" and isinstance(obj, UTCDateTime):
        return "sa.DateTime(timezone=True)"
    return False


def _configure(connection) -> None:  # type: ignore[no-untyped-def]
    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        render_as_batch=True,  # SQLite cannot ALTER most things: recreate the table instead
        compare_type=True,
        compare_server_default=True,
        render_item=_render_item,
    )


def run_migrations_offline() -> None:
    context.configure(
        url=config.get_main_option("sqlalchemy.url") or os.environ.get("SPARC_DATABASE_URL", DEFAULT_URL),
        target_metadata=target_metadata,
        literal_binds=True,
        render_as_batch=True,
    )
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    connection = config.attributes.get("connection")
    if connection is not None:
        _configure(connection)
        with context.begin_transaction():
            context.run_migrations()
        return
    url = os.environ.get("SPARC_DATABASE_URL") or config.get_main_option("sqlalchemy.url") or DEFAULT_URL
    database = open_database(url)
    try:
        with database.writer.connect() as conn:
            if database.is_sqlite:
                conn.connection.driver_connection.execute("PRAGMA foreign_keys = OFF")  # type: ignore[union-attr]
            _configure(conn)
            with context.begin_transaction():
                context.run_migrations()
            conn.commit()
    finally:
        database.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
