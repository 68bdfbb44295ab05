"""Export: one tidy row per step, the session's settings as columns, in CSV, JSONL or Parquet.

Beside the data goes a Frictionless ``datapackage.json``: the codebook, with the type, unit,
levels and meaning of every column. The Parquet file carries the same codebook in its schema
metadata (and each column's description and unit in the field metadata), keeps exact types and
stores times as ``timestamp[us, tz=UTC]``. In CSV and JSONL times are ISO 8601 with ``Z``.

The web layer serves ``GET /api/sessions/{id}/steps?format=...`` with :func:`export_bytes`;
``sparc export`` writes files with :func:`write_export`.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from app.domain import ACTION_NAMES, STATE_NAMES, Action, SessionSpec
from app.sessions.coaching import expert_actions, quality_of
from app.sessions.codebook import (
    COLUMN_NAMES,
    EXPORT_VERSION,
    MEDIA_TYPES,
    SESSION_COLUMNS,
    STEP_COLUMNS,
    STUDY_COLUMNS,
    arrow_schema,
    datapackage,
)
from app.store import SessionInfo, Store, StoreError

FORMATS: tuple[str, ...] = ("csv", "jsonl", "parquet")


# -- choosing sessions ------------------------------------------------------------------------


def select_sessions(
    store: Store, session_ids: Sequence[str] = (), *, study: str | None = None, **filters: Any
) -> list[SessionInfo]:
    """The sessions named (each must exist) and matching every filter of
    :meth:`~app.store.Store.list_sessions`; all sessions if none is named. ``study``: only that
    study's sessions (its practice too; ``StudyNotFound`` for an unknown study)."""
    for session_id in session_ids:
        store.get_session(session_id)  # SessionNotFound names the first unknown id
    ids = list(session_ids)
    if study is not None:
        store.studies.study(study)  # StudyNotFound names it
        of_study = [t.session_id for t in store.studies.sessions(study)]
        ids = [i for i in ids if i in of_study] if ids else of_study
        if not ids:
            return []
    return store.list_sessions(ids=ids or None, **filters)


# -- building the table -----------------------------------------------------------------------


def export_table(store: Store, sessions: Sequence[SessionInfo]) -> pa.Table:
    """Every step of ``sessions`` (in their order), as an Arrow table with the export schema."""
    cols: dict[str, list[Any]] = {name: [] for name in COLUMN_NAMES}
    names = [c.name for c in STEP_COLUMNS if not c.derived]
    for info in sessions:
        rows = store.step_columns(info.id, names)
        rows = _with_expert(rows, names, info.spec, store.expert_actions(info.id))
        for c in SESSION_COLUMNS:
            assert c.of is not None
            cols[c.name].extend([c.of(info)] * len(rows))
        tie = store.studies.session(info.id)
        for c in STUDY_COLUMNS:
            assert c.of_study is not None
            cols[c.name].extend([c.of_study(tie)] * len(rows))
        by_name = list(zip(*rows, strict=True)) if rows else [()] * len(_STEP_NAMES)
        for name, values in zip(_STEP_NAMES, by_name, strict=True):
            if name in _ACTION_COLUMNS:
                cols[name].extend(None if v is None else ACTION_NAMES[v] for v in values)
            elif name in _BOOLEAN_COLUMNS:
                cols[name].extend(None if v is None else bool(v) for v in values)
            else:
                cols[name].extend(values)
    return pa.table(cols, schema=arrow_schema(_file_metadata(sessions, len(cols["step"]))))


def _with_expert(
    rows: list[tuple[Any, ...]], names: list[str], spec: SessionSpec, stored: list[Action | None]
) -> list[tuple[Any, ...]]:
    """The rows with the expert's choice (stored, or derived for old steps) and the quality; an
    observed child has no expert: both are empty (not zero)."""
    at = {n: names.index(n) for n in ("proposed_action", "executed_action", "expert_action")}
    if spec.observed:
        return [
            (*values[: at["expert_action"]], None, *values[at["expert_action"] + 1 :], None)
            for values in rows
        ]
    state = [names.index(n) for n in STATE_NAMES]
    experts = expert_actions(spec, [[row[i] for i in state] for row in rows], stored[: len(rows)])
    out = []
    for values, expert in zip(rows, experts, strict=True):
        row = list(values)
        row[at["expert_action"]] = int(expert)
        judged = quality_of(Action(row[at["proposed_action"]]), Action(row[at["executed_action"]]), expert)
        out.append((*row, judged.value))
    return out


# The derived column is the last of the step columns (``_with_expert`` appends it; a test checks).
_STEP_NAMES = [c.name for c in STEP_COLUMNS]


_ACTION_COLUMNS = frozenset(c.name for c in STEP_COLUMNS if c.levels == ACTION_NAMES)
_BOOLEAN_COLUMNS = frozenset(c.name for c in STEP_COLUMNS if c.type == "boolean")


def _file_metadata(sessions: Sequence[SessionInfo], rows: int) -> dict[str, str]:
    return {
        "sparc.export_version": EXPORT_VERSION,
        "sparc.sessions": json.dumps([s.id for s in sessions]),
        "sparc.rows": str(rows),
        "sparc.datapackage": json.dumps(
            datapackage("steps.parquet", "parquet", sessions=sessions, rows=rows)
        ),
    }


# -- writing ------------------------------------------------------------------------------------


def _iso(value: datetime | None) -> str | None:
    if value is None:
        return None
    return value.astimezone(UTC).isoformat().replace("+00:00", "Z")


def to_bytes(table: pa.Table, fmt: str) -> bytes:
    """The table serialised as ``fmt`` (csv, jsonl, json or parquet)."""
    if fmt == "parquet":
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink, compression="zstd")
        return bytes(sink.getvalue().to_pybytes())
    if fmt == "csv":
        buffer = io.BytesIO()
        safe = neutralise_formulas(_iso_table(table))
        pacsv.write_csv(safe, buffer, pacsv.WriteOptions(quoting_style="needed"))
        return buffer.getvalue()
    if fmt in ("jsonl", "json"):
        text = _iso_table(table)
        names = text.column_names
        encode = json.JSONEncoder(allow_nan=False).encode
        lines = [
            encode(dict(zip(names, row, strict=True)))
            for row in zip(*(c.to_pylist() for c in text.columns), strict=True)
        ]
        if fmt == "json":
            return ("[" + ",\n".join(lines) + "]").encode()
        return "".join(line + "\n" for line in lines).encode()
    raise StoreError(f"unknown export format {fmt!r}: expected one of {', '.join(FORMATS)}")


#: What makes a spreadsheet read a cell as a formula (OWASP's list for CSV injection).
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def neutralise_formula(text: str | None) -> str | None:
    """A text cell a spreadsheet would evaluate (``=HYPERLINK(...)``, ``@SUM(...)``), with a ``'`` before it.

    Spreadsheets show the leading apostrophe as "this is text" and evaluate nothing; only CSV needs
    it (JSONL and Parquet keep the exact text, and numbers are never touched).
    """
    if text is not None and text.startswith(FORMULA_STARTS):
        return "'" + text
    return text


def neutralise_formulas(table: pa.Table) -> pa.Table:
    """The table with every text cell passed through :func:`neutralise_formula`."""
    for i, field in enumerate(table.schema):
        if pa.types.is_string(field.type):
            safe = pa.array([neutralise_formula(v) for v in table.column(i).to_pylist()], type=pa.string())
            table = table.set_column(i, field, safe)
    return table


def _iso_table(table: pa.Table) -> pa.Table:
    """Times as ISO 8601 UTC text with microseconds and ``Z`` (exact, and what Frictionless expects)."""
    for i, field in enumerate(table.schema):
        if pa.types.is_timestamp(field.type):
            text = pa.array([_iso(v) for v in table.column(i).to_pylist()], type=pa.string())
            table = table.set_column(i, pa.field(field.name, pa.string(), metadata=field.metadata), text)
    return table


def export_bytes(store: Store, session_ids: Sequence[str], fmt: str) -> tuple[bytes, str]:
    """``(data, media type)`` of the sessions' steps (for ``GET /api/sessions/{id}/steps``)."""
    if fmt not in (*FORMATS, "json"):
        raise StoreError(f"unknown export format {fmt!r}: expected one of {', '.join((*FORMATS, 'json'))}")
    sessions = [store.get_session(sid) for sid in session_ids]
    return to_bytes(export_table(store, sessions), fmt), MEDIA_TYPES[fmt]


@dataclass(frozen=True, slots=True)
class ExportResult:
    """What :func:`write_export` wrote."""

    path: Path
    datapackage: Path
    rows: int
    sessions: int


def write_export(store: Store, sessions: Sequence[SessionInfo], fmt: str, out: str | Path) -> ExportResult:
    """Write the sessions' steps to ``out`` and the codebook to ``datapackage.json`` beside it.

    Both files are written to a temporary name and renamed into place, so a failure (a full
    disk, a read-only folder) leaves any earlier export untouched.
    """
    if fmt not in FORMATS:
        raise StoreError(f"unknown export format {fmt!r}: expected one of {', '.join(FORMATS)}")
    out = Path(out)
    if out.is_dir():
        raise StoreError(
            f"{str(out)!r} is a folder; give the export file's path, e.g. {str(out / ('steps.' + fmt))!r}"
        )
    package_path = out.parent / "datapackage.json"
    if package_path.is_dir():
        raise StoreError(f"cannot write the codebook: {str(package_path)!r} is a folder")
    table = export_table(store, sessions)
    data = to_bytes(table, fmt)
    package = datapackage(out.name, fmt, sessions=sessions, rows=table.num_rows)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with (
            _staged(out, data) as commit_data,
            _staged(package_path, (json.dumps(package, indent=2) + "\n").encode()) as commit_package,
        ):
            commit_data()
            commit_package()
    except OSError as err:
        raise StoreError(f"cannot write the export to {str(out)!r}: {err.strerror or err}") from err
    return ExportResult(out, package_path, table.num_rows, len(sessions))


@contextlib.contextmanager
def _staged(path: Path, data: bytes) -> Iterator[Callable[[], None]]:
    """Write ``data`` to a temporary file beside ``path``; the yielded function renames it into place."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

        def commit() -> None:
            tmp.replace(path)

        yield commit
    finally:
        tmp.unlink(missing_ok=True)
