"""``sparc retrain``: train a learner offline on stored supervised decisions and save it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from app.cli import fail
from app.cli.db import DbOption, open_store
from app.cli.export import (
    ConditionOption,
    ProfileOption,
    SessionsArgument,
    SinceOption,
    UntilOption,
    choose_sessions,
)


def retrain(
    sessions: SessionsArgument = None,
    learner: Annotated[
        str, typer.Option("--learner", "-l", help="The learner to train: sparc or paper.")
    ] = "sparc",
    epochs: Annotated[int, typer.Option(help="Passes over the decisions.")] = 1,
    seed: Annotated[
        int, typer.Option(help="Seed of the fresh learner and of the order of the decisions.")
    ] = 0,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Model file (default: models/LEARNER.pt).")
    ] = None,
    profile: ProfileOption = None,
    from_learner: Annotated[
        list[str] | None,
        typer.Option("--from-learner", help="Only sessions run with this learner (repeatable)."),
    ] = None,
    condition: ConditionOption = None,
    since: SinceOption = None,
    until: UntilOption = None,
    db: DbOption = None,
) -> None:
    """Train LEARNER on the decisions of the chosen supervised sessions (state -> executed action)."""
    from app.learner import LEARNERS
    from app.store import StoreError, save_model
    from app.store.retrain import train, training_data

    if learner not in LEARNERS:
        raise fail(f"unknown learner {learner!r}: expected one of {', '.join(LEARNERS)}")
    if epochs <= 0:
        raise fail(f"epochs must be positive, got {epochs}")
    if seed < 0:
        raise fail(f"seed must be non-negative, got {seed}")
    path = out or Path("models") / f"{learner}.pt"
    store = open_store(db)
    try:
        chosen = choose_sessions(
            store,
            sessions,
            profile=profile,
            learner=from_learner,
            condition=condition,
            since=since,
            until=until,
        )
        data = training_data(store, chosen)
        model = train(data, learner=learner, epochs=epochs, seed=seed)
        save_model(
            model,
            path,
            metadata={
                "sessions": list(data.sessions),
                "profiles": sorted({s.spec.profile for s in chosen if s.id in data.sessions}),
                "decisions": len(data.actions),
                "epochs": epochs,
                "seed": seed,
            },
        )
    except StoreError as err:
        raise fail(str(err)) from None
    finally:
        store.db.dispose()
    typer.echo(
        f"trained {learner} on {len(data.actions)} decisions of {len(data.sessions)} sessions -> {path}"
    )


def register(cli: typer.Typer) -> None:
    """Add ``sparc retrain``."""
    cli.command("retrain")(retrain)
