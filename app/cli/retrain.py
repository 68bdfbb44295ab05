"""``sparc retrain``: train a learner offline on stored supervised decisions and save it."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from app.cli.db import DbOption, open_store
from app.cli.errors import fail
from app.cli.export import (
    ConditionOption,
    ProfileOption,
    SessionsArgument,
    SinceOption,
    UntilOption,
    choose_sessions,
)

if TYPE_CHECKING:
    from app.store import SessionInfo, Store

LearnerOption = Annotated[str, typer.Option("--learner", "-l", help="The learner to train: sparc or paper.")]
EpochsOption = Annotated[int, typer.Option(help="Passes over the decisions.")]
SeedOption = Annotated[int, typer.Option(help="Seed of the fresh learner and of the order of the decisions.")]
OutOption = Annotated[
    Path | None, typer.Option("--out", "-o", help="Model file (default: models/LEARNER.pt).")
]
FromLearnerOption = Annotated[
    list[str] | None, typer.Option("--from-learner", help="Only sessions run with this learner (repeatable).")
]


def retrain(
    sessions: SessionsArgument = None,
    learner: LearnerOption = "sparc",
    epochs: EpochsOption = 1,
    seed: SeedOption = 0,
    out: OutOption = None,
    profile: ProfileOption = None,
    from_learner: FromLearnerOption = None,
    condition: ConditionOption = None,
    since: SinceOption = None,
    until: UntilOption = None,
    db: DbOption = None,
) -> None:
    """Train LEARNER on the decisions of the chosen supervised sessions (state -> executed action)."""
    from app.domain import InvalidSpec, LearnerName
    from app.store import StoreError

    try:
        LearnerName.parse(learner)
    except ValueError as exc:
        raise fail(str(exc)) from None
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
            since=since,
            until=until,
            profile=profile,
            learner=from_learner,
            condition=condition,
        )
        decisions, used = _train_and_save(store, chosen, learner=learner, epochs=epochs, seed=seed, path=path)
    except (StoreError, InvalidSpec) as err:
        raise fail(str(err)) from None
    finally:
        store.close()
    typer.echo(f"trained {learner} on {decisions} decisions of {used} sessions -> {path}")


def _train_and_save(
    store: Store, chosen: list[SessionInfo], *, learner: str, epochs: int, seed: int, path: Path
) -> tuple[int, int]:
    """Train on the chosen sessions' decisions and save the model; (decisions, sessions) used."""
    from app.sessions.model_files import save_model
    from app.sessions.retrain import train, training_data

    data = training_data(store, chosen)
    model = train(data, learner=learner, epochs=epochs, seed=seed)
    metadata = {
        "sessions": list(data.sessions),
        "profiles": sorted({s.spec.profile.value for s in chosen if s.id in data.sessions}),
        "decisions": len(data.actions),
        "epochs": epochs,
        "seed": seed,
    }
    save_model(model, path, metadata=metadata)
    return len(data.actions), len(data.sessions)


def register(cli: typer.Typer) -> None:
    """Add ``sparc retrain``."""
    cli.command("retrain")(retrain)
