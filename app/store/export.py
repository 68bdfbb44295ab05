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
from typing import Any, cast

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
from sqlalchemy import Table, select

from app.domain import ACTION_NAMES, CONDITIONS, DECISION_KINDS
from app.store.database import translate_errors
from app.store.errors import SessionNotFound, StoreError
from app.store.models import STATUSES, SUPERVISOR_KINDS, SessionModel, StepModel
from app.store.repository import SessionInfo, Store

FORMATS: tuple[str, ...] = ("csv", "jsonl", "parquet")
MEDIA_TYPES = {
    "csv": "text/csv; charset=utf-8",
    "jsonl": "application/x-ndjson",
    "json": "application/json",
    "parquet": "application/vnd.apache.parquet",
}
EXPORT_VERSION = "1"
_STEPS = cast(Table, StepModel.__table__)
_SESSIONS = cast(Table, SessionModel.__table__)


# -- the codebook -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Column:
    """One exported column and what it means."""

    name: str
    type: str
    """Frictionless type: string, integer, number, boolean, datetime, object."""
    description: str
    unit: str | None = None
    levels: tuple[str, ...] | None = None


_UNIT = "fraction in [0, 1]"
_ACTION = "one of encouragement, waving, proposition"

COLUMNS: tuple[Column, ...] = (
    Column("session_id", "string", "Id of the session (uuid4, hex)."),
    Column("session_name", "string", "Name given to the session."),
    Column(
        "profile",
        "string",
        "The child's profile: the paper's three children or custom thresholds.",
        levels=("high", "asymmetric", "low", "custom"),
    ),
    Column("motivation_threshold", "number", "Motivation at or above which a proposition succeeds.", _UNIT),
    Column("engagement_threshold", "number", "Engagement at or above which a proposition succeeds.", _UNIT),
    Column("learner", "string", "The learner proposing actions.", levels=("sparc", "paper", "random")),
    Column("learner_config", "object", "Overrides of the learner's configuration (JSON object)."),
    Column("seed", "integer", "Seed of the child's reset and of the learner."),
    Column("countdown_s", "number", "Supervisor's window per proposal; empty: no countdown.", "s"),
    Column(
        "condition",
        "string",
        "supervised: the supervisor's action runs; unsupervised/autonomous: the "
        "proposal runs (autonomous: the learner does not learn).",
        levels=CONDITIONS,
    ),
    Column(
        "supervisor_kind",
        "string",
        "Who decided: a person, a script or an API client.",
        levels=SUPERVISOR_KINDS,
    ),
    Column("pretrained", "string", "Model the learner started from (sparc retrain); empty: from scratch."),
    Column("session_created_at", "datetime", "When the session was created (UTC)."),
    Column("session_ended_at", "datetime", "When the session ended (UTC); empty if it has not."),
    Column("session_status", "string", "The session's status at export time.", levels=STATUSES),
    Column("step", "integer", "Index of the step in the session, from 0."),
    Column("performance", "number", "Child's performance before the step.", _UNIT),
    Column("engagement", "number", "Child's engagement before the step.", _UNIT),
    Column("motivation", "number", "Child's motivation before the step.", _UNIT),
    Column("proposed_action", "string", "The action the learner proposed.", levels=ACTION_NAMES),
    Column(
        "score_encouragement",
        "number",
        "Learner's output for encouragement (paper: in [-1, 1]).",
        "learner output",
    ),
    Column("score_waving", "number", "Learner's output for waving.", "learner output"),
    Column("score_proposition", "number", "Learner's output for proposition.", "learner output"),
    Column("confidence", "number", "Learner's confidence in its proposal.", _UNIT),
    Column(
        "decision",
        "string",
        "accepted: confirmed; overridden: another action ran; timed_out: no answer "
        "before the deadline, the proposal ran (passive acceptance); autonomous: nobody was asked.",
        levels=DECISION_KINDS,
    ),
    Column(
        "supervisor_action",
        "string",
        "What the supervisor chose (or would have); empty: no answer.",
        levels=ACTION_NAMES,
    ),
    Column("executed_action", "string", "The action that ran.", levels=ACTION_NAMES),
    Column(
        "intervened",
        "boolean",
        "Supervised: the executed action differs from the proposal. Otherwise: "
        "the supervisor disagreed with it.",
    ),
    Column("reward", "number", "Change in the child's performance over the step.", "performance change"),
    Column(
        "response_time_ms", "number", "Supervisor's response time; empty if unknown or timed out.", "ms"
    ),
    Column("proposal_id", "string", "Id of the proposal (live sessions); empty for batch runs."),
    Column("proposed_at", "datetime", "When the proposal was made (UTC); empty for batch runs."),
    Column("deadline", "datetime", "When the proposal would run without an answer (UTC); empty: none."),
    Column("decided_at", "datetime", "When the decision was taken (UTC); empty for batch runs."),
    Column("performance_after", "number", "Child's performance after the step.", _UNIT),
    Column("engagement_after", "number", "Child's engagement after the step.", _UNIT),
    Column("motivation_after", "number", "Child's motivation after the step.", _UNIT),
)
COLUMN_NAMES: tuple[str, ...] = tuple(c.name for c in COLUMNS)

_ARROW_TYPES = {
    "string": pa.string(),
    "object": pa.string(),
    "integer": pa.int64(),
    "number": pa.float64(),
    "boolean": pa.bool_(),
    "datetime": pa.timestamp("us", tz="UTC"),
}


def arrow_schema(metadata: dict[str, str] | None = None) -> pa.Schema:
    """The export's Arrow schema; each field carries its description and unit."""
    fields = []
    for c in COLUMNS:
        meta = {"description": c.description}
        if c.unit:
            meta["unit"] = c.unit
        if c.levels:
            meta["levels"] = json.dumps(list(c.levels))
        fields.append(pa.field(c.name, _ARROW_TYPES[c.type], nullable=True, metadata=meta))
    return pa.schema(fields, metadata=metadata)


def datapackage(path: str, fmt: str, *, sessions: Sequence[SessionInfo], rows: int) -> dict[str, Any]:
    """The Frictionless Data Package describing an export file."""
    fields = []
    for c in COLUMNS:
        field: dict[str, Any] = {"name": c.name, "type": c.type, "description": c.description}
        if c.type == "datetime":
            field["format"] = "default"  # ISO 8601, UTC ("Z")
        if c.unit:
            field["unit"] = c.unit
        if c.levels:
            field["constraints"] = {"enum": list(c.levels)}
            field["categories"] = list(c.levels)
        fields.append(field)
    resource: dict[str, Any] = {
        "name": "steps",
        "path": path,
        "format": fmt,
        "mediatype": MEDIA_TYPES[fmt].split(";")[0],
        "encoding": "utf-8",
        "profile": "tabular-data-resource" if fmt == "csv" else "data-resource",
        "description": "One row per executed step of a SPARC Studio session; the session's settings repeat "
        "on every row.",
        "schema": {"fields": fields, "primaryKey": ["session_id", "step"], "missingValues": [""]},
        "sparc": {"sessions": [s.id for s in sessions], "rows": rows},
    }
    if fmt == "csv":
        resource["dialect"] = {"delimiter": ",", "header": True, "quoteChar": '"'}
    return {
        "profile": "tabular-data-package",
        "name": "sparc-studio-steps",
        "title": "SPARC Studio: supervised decisions, one row per step",
        "created": datetime.now(UTC).isoformat().replace("+00:00", "Z"),
        "sparc_export_version": EXPORT_VERSION,
        "resources": [resource],
    }


# -- choosing sessions ------------------------------------------------------------------------


def select_sessions(
    store: Store,
    session_ids: Sequence[str] = (),
    *,
    profile: str | Sequence[str] | None = None,
    learner: str | Sequence[str] | None = None,
    condition: str | Sequence[str] | None = None,
    since: datetime | None = None,
    until: datetime | None = None,
    status: str | Sequence[str] | None = None,
) -> list[SessionInfo]:
    """The sessions named (each must exist) and matching every filter; all sessions if none named."""
    for session_id in session_ids:
        store.get_session(session_id)  # SessionNotFound names the first unknown id
    return store.list_sessions(
        ids=list(session_ids) or None,
        profile=profile,
        learner=learner,
        condition=condition,
        since=since,
        until=until,
        status=status,
    )


# -- building the table -----------------------------------------------------------------------


def export_table(store: Store, sessions: Sequence[SessionInfo]) -> pa.Table:
    """Every step of ``sessions`` (in their order), as an Arrow table with the export schema."""
    cols: dict[str, list[Any]] = {name: [] for name in COLUMN_NAMES}
    step_columns = [c for c in _STEPS.c if c.name != "session_id"]
    with translate_errors("reading steps for export"), store.db.engine.connect() as conn:
        for info in sessions:
            rows = conn.execute(
                select(*step_columns).where(_STEPS.c.session_id == info.id).order_by(_STEPS.c.step)
            ).all()
            if (
                not rows
                and conn.execute(select(_SESSIONS.c.id).where(_SESSIONS.c.id == info.id)).first() is None
            ):
                raise SessionNotFound(info.id)
            _append_session(cols, info, rows, [c.name for c in step_columns])
    return pa.table(cols, schema=arrow_schema(_file_metadata(sessions, len(cols["step"]))))


def _append_session(
    cols: dict[str, list[Any]], info: SessionInfo, rows: Sequence[Any], names: list[str]
) -> None:
    n = len(rows)
    spec = info.spec
    settings = {
        "session_id": info.id,
        "session_name": spec.name,
        "profile": spec.profile,
        "motivation_threshold": spec.motivation_threshold,
        "engagement_threshold": spec.engagement_threshold,
        "learner": spec.learner,
        "learner_config": json.dumps(spec.learner_config, sort_keys=True),
        "seed": spec.seed,
        "countdown_s": spec.countdown_s,
        "condition": spec.condition,
        "supervisor_kind": spec.supervisor_kind,
        "pretrained": spec.pretrained,
        "session_created_at": info.created_at,
        "session_ended_at": info.ended_at,
        "session_status": info.status,
    }
    for name, value in settings.items():
        cols[name].extend([value] * n)
    by_name = list(zip(*rows, strict=True)) if rows else [()] * len(names)
    for name, values in zip(names, by_name, strict=True):
        if name in ("proposed_action", "executed_action", "supervisor_action"):
            cols[name].extend(None if v is None else ACTION_NAMES[v] for v in values)
        elif name == "intervened":
            cols[name].extend(bool(v) for v in values)
        else:
            cols[name].extend(values)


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
        pacsv.write_csv(_iso_table(table), buffer, pacsv.WriteOptions(quoting_style="needed"))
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
