"""The reads of a decision log that export, retraining and warnings make (part of :class:`Store`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import false, or_, select

from app.domain import Action, DecisionKind
from app.engine import StepRecord
from app.store.database import Database, translate_errors
from app.store.errors import SessionNotFound, StoreError
from app.store.rows import (
    GET_SESSION,
    STATE_COLUMNS,
    STEPS,
    record_of,
    tallied_steps_of,
)


class LogQueries:
    """Reads over stored steps, by column or by kind of decision."""

    db: Database

    def step_columns(self, session_id: str, names: Sequence[str]) -> list[tuple[Any, ...]]:
        """Chosen columns of the session's stored steps, in step order (export and retraining)."""
        unknown = [n for n in names if n not in STEPS.c]
        if unknown:
            raise StoreError(f"no step column named {', '.join(unknown)}")
        query = (
            select(*(STEPS.c[n] for n in names))
            .where(STEPS.c.session_id == session_id)
            .order_by(STEPS.c.step)
        )
        with translate_errors("reading steps"), self.db.engine.connect() as conn:
            if conn.execute(GET_SESSION, {"sid": session_id}).first() is None:
                raise SessionNotFound(session_id)
            return [tuple(row) for row in conn.execute(query)]

    def expert_actions(self, session_id: str) -> list[Action | None]:
        """The expert's choice at each of the session's steps, in step order, as stored
        (``docs/coaching.md``); ``None`` where it is not known (a step stored before coaching, or
        by a batch run that did not give it): ``app.sessions.coaching`` derives those."""
        return [None if e is None else Action(e) for (e,) in self.step_columns(session_id, ["expert_action"])]

    def teaching_decisions(
        self, session_ids: Sequence[str], kinds: Sequence[DecisionKind]
    ) -> list[tuple[float, float, float, int]]:
        """(performance, engagement, motivation, executed action) of the steps of ``kinds``.

        Session by session in the order given, each in step order (so that a training run on them
        is a pure function of the choice of sessions). Excluded steps taught nothing: left out.
        """
        state = [STEPS.c[c] for c in STATE_COLUMNS]
        out: list[tuple[float, float, float, int]] = []
        with translate_errors("reading decisions"), self.db.engine.connect() as conn:
            for session_id in session_ids:
                query = (
                    select(*state, STEPS.c.executed_action)
                    .where(
                        STEPS.c.session_id == session_id,
                        STEPS.c.decision.in_([k.value for k in kinds]),
                        STEPS.c.excluded == false(),
                    )
                    .order_by(STEPS.c.step)
                )
                out.extend((row[0], row[1], row[2], int(row[3])) for row in conn.execute(query))
        return out

    def setbacks(self, session_ids: Sequence[str]) -> list[tuple[str, StepRecord]]:
        """``(session id, step)`` of ``session_ids`` where the proposal was overridden or performance fell.

        What a proposal's warnings are drawn from (``app.sessions.warnings``); sessions that are
        not stored here are skipped (a model may have been trained in another database).
        """
        steps = tallied_steps_of(session_ids)
        query = (
            select(steps)
            .where(or_(steps.c.decision == DecisionKind.OVERRIDDEN.value, steps.c.reward < 0))
            .order_by(steps.c.session_id, steps.c.step)
        )
        with translate_errors("reading setbacks"), self.db.engine.connect() as conn:
            return [(row["session_id"], record_of(row)) for row in conn.execute(query).mappings()]
