"""``sparc export``: stored steps as one tidy file (CSV, JSONL or Parquet) plus its codebook."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from app.cli.db import DbOption, open_store
from app.cli.errors import fail

if TYPE_CHECKING:
    from app.store import SessionInfo, Store

ProfileOption = Annotated[
    list[str] | None, typer.Option("--profile", help="Only this child profile (repeatable).")
]
ConditionOption = Annotated[
    list[str] | None, typer.Option("--condition", help="Only this condition (repeatable).")
]
SinceOption = Annotated[
    str | None, typer.Option("--since", help="Only sessions created at or after this ISO date/time (UTC).")
]
UntilOption = Annotated[
    str | None, typer.Option("--until", help="Only sessions created before this ISO date/time (UTC).")
]
StudyOption = Annotated[
    str | None, typer.Option("--study", help="Only the sessions of this study (its id: sparc study list).")
]
SessionsArgument = Annotated[
    list[str] | None, typer.Argument(help="Session ids (default: every session matching the filters).")
]


def parse_when(value: str | None, option: str) -> datetime | None:
    """An ISO 8601 date or date-time; naive values are UTC."""
    if value is None:
        return None
    try:
        when = datetime.fromisoformat(value.strip().replace("Z", "+00:00"))
    except ValueError:
        raise fail(
            f"{option} must be an ISO 8601 date or date-time (e.g. 2026-12-01), got {value!r}"
        ) from None
    return when.replace(tzinfo=UTC) if when.tzinfo is None else when.astimezone(UTC)


def choose_sessions(
    store: Store,
    sessions: list[str] | None,
    *,
    profile: list[str] | None,
    learner: list[str] | None,
    condition: list[str] | None,
    since: str | None,
    until: str | None,
    study: str | None = None,
) -> list[SessionInfo]:
    """The sessions named and filtered; an unknown id or an empty choice is an error."""
    from app.sessions.export import select_sessions
    from app.store import StoreError

    try:
        chosen = select_sessions(
            store,
            sessions or [],
            profile=profile or None,
            learner=learner or None,
            condition=condition or None,
            since=parse_when(since, "--since"),
            until=parse_when(until, "--until"),
            study=study,
        )
    except StoreError as err:
        raise fail(str(err)) from None
    if not chosen:
        raise fail("no sessions match")
    return chosen


def export(
    sessions: SessionsArgument = None,
    fmt: Annotated[str, typer.Option("--format", "-f", help="csv, jsonl or parquet.")] = "csv",
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Output file (default: export/steps.FORMAT).")
    ] = None,
    profile: ProfileOption = None,
    learner: Annotated[
        list[str] | None, typer.Option("--learner", help="Only sessions of this learner (repeatable).")
    ] = None,
    condition: ConditionOption = None,
    since: SinceOption = None,
    until: UntilOption = None,
    study: StudyOption = None,
    db: DbOption = None,
) -> None:
    """Write every step of the chosen sessions, one row each, and datapackage.json beside it."""
    from app.sessions.export import FORMATS, write_export
    from app.store import StoreError

    fmt = fmt.lower()
    if fmt not in FORMATS:
        raise fail(f"unknown format {fmt!r}: expected one of {', '.join(FORMATS)}")
    path = out or Path("export") / f"steps.{fmt}"
    store = open_store(db)
    try:
        chosen = choose_sessions(
            store,
            sessions,
            profile=profile,
            learner=learner,
            condition=condition,
            since=since,
            until=until,
            study=study,
        )
        result = write_export(store, chosen, fmt, path)
    except StoreError as err:
        raise fail(str(err)) from None
    finally:
        store.close()
    typer.echo(
        f"wrote {result.rows} steps of {result.sessions} sessions to {result.path} "
        f"(codebook: {result.datapackage})"
    )


def register(cli: typer.Typer) -> None:
    """Add ``sparc export``."""
    cli.command("export")(export)
