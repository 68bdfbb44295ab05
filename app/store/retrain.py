"""Retraining: a learner trained offline on stored supervised decisions (state → executed action).

The paper's "generic strategy learned from earlier children, then fine-tuned under
supervision": ``sparc retrain`` picks sessions with the export's filters, trains a fresh learner
on what the supervisors let run, and saves it with :func:`~app.store.pretrained.save_model`;
a new session (``SessionSpec.pretrained``) or ``sparc simulate --pretrained`` starts from it.
A learner that can tell prior knowledge from the new child's (``as_prior``: the sparc learner)
is returned already marked, so every session started from the saved model fine-tunes on its
child (``docs/learners.md``, "Starting from earlier children").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from sqlalchemy import Table, select

from app.learner import make_learner
from app.store.database import translate_errors
from app.store.errors import StoreError
from app.store.models import StepModel
from app.store.repository import SessionInfo, Store

_STEPS = cast(Table, StepModel.__table__)

#: Decisions a supervisor stood behind: actively (accepted, overridden) or passively (timed_out).
TEACHING_DECISIONS = ("accepted", "overridden", "timed_out")


@dataclass(frozen=True, slots=True)
class TrainingData:
    """States and the actions the supervisor let run on them."""

    states: np.ndarray
    """Shape (n, 3), float32: performance, engagement, motivation."""
    actions: np.ndarray
    """Shape (n,), int64: the executed action."""
    sessions: tuple[str, ...]


def training_data(store: Store, sessions: Sequence[SessionInfo]) -> TrainingData:
    """The supervised decisions of ``sessions`` (other conditions taught nothing and are skipped)."""
    ids = [s.id for s in sessions if s.spec.condition == "supervised"]
    states: list[tuple[float, float, float]] = []
    actions: list[int] = []
    # Session by session in the order given (ids are random: ordering by them would make the
    # training order, hence the model, differ from run to run).
    with translate_errors("reading decisions"), store.db.engine.connect() as conn:
        for session_id in ids:
            query = (
                select(
                    _STEPS.c.performance, _STEPS.c.engagement, _STEPS.c.motivation, _STEPS.c.executed_action
                )
                .where(_STEPS.c.session_id == session_id, _STEPS.c.decision.in_(TEACHING_DECISIONS))
                .order_by(_STEPS.c.step)
            )
            for p, e, m, a in conn.execute(query):
                states.append((p, e, m))
                actions.append(int(a))
    return TrainingData(
        np.asarray(states, dtype=np.float32).reshape(-1, 3),
        np.asarray(actions, dtype=np.int64),
        tuple(ids),
    )


def train(
    data: TrainingData,
    *,
    learner: str = "sparc",
    epochs: int = 1,
    seed: int = 0,
    config: dict[str, Any] | None = None,
) -> Any:
    """A fresh learner trained on ``data``: ``epochs`` passes, each in a seeded random order.

    Then, if the learner has ``as_prior`` (sparc), what it learnt is marked as prior knowledge
    for the new child it will meet.
    """
    if epochs <= 0:
        raise StoreError(f"epochs must be positive, got {epochs}")
    if learner == "random":
        raise StoreError("the random learner learns nothing; retrain 'paper' or 'sparc'")
    if len(data.actions) == 0:
        raise StoreError("no supervised decisions match: nothing to train on")
    try:
        model = make_learner(learner, seed=seed, **(config or {}))
    except (TypeError, ValueError) as err:
        raise StoreError(f"cannot make the {learner!r} learner: {err}") from err
    fit = getattr(model, "fit", None)
    if callable(fit):
        # A learner that trains on a whole data set at once (the sparc learner may).
        fit(data.states, data.actions, epochs=epochs)
    else:
        order_rng = np.random.default_rng(seed)
        for _ in range(epochs):
            for i in order_rng.permutation(len(data.actions)):
                model.learn(data.states[i], int(data.actions[i]))
    as_prior = getattr(model, "as_prior", None)
    if callable(as_prior):
        as_prior()
    return model
