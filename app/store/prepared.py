"""The decision path's two statements, compiled once per dialect and run on the driver's cursor.

Every live decision writes one step row and moves its session's counters on (``append_step``).
SQLAlchemy's ``Connection.execute`` of a cached Core statement still costs about 70 µs here for the
step's 31-column insert, against about 30 µs for the same statement on the driver's own cursor
(``docs/lab/2026-12-scaling-history.md``, "The decision's own CPU"): it builds an execution
context, looks up the
compiled form, processes each parameter and wraps the cursor's result. :class:`Prepared` does
only what that path does for these statements: the SQL that SQLAlchemy compiles for the
connection's dialect (so SQLite and PostgreSQL each get their own), each parameter through its
column type's own bind processor (the public ``TypeEngine.bind_processor``: aware datetimes to
SQLite's text, booleans), in the dialect's parameter style, on the transaction's DBAPI connection.
A driver error is raised as SQLAlchemy's ``DBAPIError`` (``translate_errors`` then says what went
wrong, as for every other statement).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from sqlalchemy import exc
from sqlalchemy.engine import Connection, Dialect
from sqlalchemy.sql import ClauseElement


@dataclass(frozen=True, slots=True)
class _Compiled:
    sql: str
    names: tuple[str, ...]
    """The parameters in the statement's order (positional styles) or all of them (named ones)."""
    positional: bool
    fixed: dict[str, Any]
    """The values the statement binds itself (a literal in a ``WHERE``)."""
    processors: tuple[tuple[str, Callable[[Any], Any]], ...]
    error: type[Exception]
    """The driver's base error class."""


class Prepared:
    """A Core statement run on the driver's cursor; ``run`` gives the rows it changed."""

    def __init__(self, statement: ClauseElement) -> None:
        self.statement = statement
        self._by_dialect: dict[tuple[type, str], _Compiled] = {}

    def run(self, conn: Connection, params: Mapping[str, Any]) -> int:
        """Execute with ``params`` (every bind parameter of the statement) in ``conn``'s transaction."""
        dialect = conn.dialect
        compiled = self._by_dialect.get((type(dialect), dialect.paramstyle)) or self._compile(dialect)
        values = {**compiled.fixed, **params}
        for name, process in compiled.processors:
            values[name] = process(values[name])
        args: Any = [values[n] for n in compiled.names] if compiled.positional else values
        cursor = conn.connection.cursor()
        try:
            cursor.execute(compiled.sql, args)
            return int(cursor.rowcount)
        except compiled.error as err:
            raise exc.DBAPIError.instance(
                compiled.sql, args, err, compiled.error, dialect=conn.dialect
            ) from err
        finally:
            cursor.close()

    def _compile(self, dialect: Dialect) -> _Compiled:
        compiled: Any = self.statement.compile(dialect=dialect)
        processors, fixed = [], {}
        for name, bind in compiled.binds.items():
            if not bind.required:
                fixed[name] = bind.effective_value
            process = bind.type.dialect_impl(dialect).bind_processor(dialect)
            if process is not None:
                processors.append((name, process))
        positional = bool(compiled.positional)
        names = tuple(compiled.positiontup) if positional else tuple(compiled.binds)
        error = dialect.loaded_dbapi.Error
        done = _Compiled(str(compiled), names, positional, fixed, tuple(processors), error)
        self._by_dialect[(type(dialect), dialect.paramstyle)] = done
        return done
