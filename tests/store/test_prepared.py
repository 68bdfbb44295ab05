"""The decision path's statements on the driver's cursor write what SQLAlchemy's own execution writes."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import select

from app.domain import SessionSpec
from app.store import Store, StoreError
from app.store.database import Database, translate_errors
from app.store.rows import ADVANCE_FROM, INSERT_ONE_STEP, INSERT_STEP, SESSIONS, STEPS, pending_params
from tests.store.test_repository import records

AT = datetime(2026, 12, 22, 9, 30, 1, 123456, tzinfo=UTC)


def row(session_id: str) -> dict[str, object]:
    """A step row's values but its step: aware datetimes (SQLite keeps naive UTC text), None,
    booleans both ways, floats."""
    return {c.name: 0.25 for c in STEPS.columns} | {
        "session_id": session_id,
        "proposed_action": 1,
        "decision": "overridden",
        "supervisor_action": None,
        "executed_action": 2,
        "intervened": True,
        "proposal_id": "p-1",
        "proposed_at": AT,
        "deadline": None,
        "decided_at": AT + timedelta(seconds=2),
        "decided_by": "ana",
        "window_s": None,
        "requires_confirmation": False,
        "excluded": False,
        "exclusion_reason": None,
        "excluded_at": None,
        "excluded_before_step": None,
        "expert_action": 0,
        "input": "key",
        "watched": None,
        "state_source": "observer",
        "state_coder": "olu",
        "robot_status": "done",
        "robot_done_at": AT + timedelta(seconds=3),
    }


def test_a_step_row_is_the_same_as_sqlalchemys_on_each_backend(store: Store, database: Database) -> None:
    info = store.create_session(SessionSpec(name="p", learner="random", seed=3))
    at = AT
    values = row(info.id)
    with database.engine.begin() as conn:
        assert INSERT_ONE_STEP.run(conn, {**values, "step": 0}) == 1
        conn.execute(INSERT_STEP, {**values, "step": 1})
    with database.engine.connect() as conn:
        rows = [dict(r) for r in conn.execute(select(STEPS).order_by(STEPS.c.step)).mappings()]
    assert [r.pop("step") for r in rows] == [0, 1]
    assert rows[0] == rows[1]
    assert rows[0]["proposed_at"] == at and rows[0]["intervened"] is True  # as they were given


def test_the_counters_move_only_from_the_step_named(store: Store, database: Database) -> None:
    info = store.create_session(SessionSpec(name="p", learner="random", seed=3))
    params = {"sid": info.id, "n_steps": 1, "n_interventions": 1, **pending_params(None)}
    with database.engine.begin() as conn:
        assert ADVANCE_FROM.run(conn, {**params, "at": 5}) == 0  # not at step 5: nothing moves
        assert ADVANCE_FROM.run(conn, {**params, "at": 0}) == 1
    with database.engine.connect() as conn:
        row = conn.execute(select(SESSIONS).where(SESSIONS.c.id == info.id)).mappings().one()
    assert (row["step_count"], row["interventions"]) == (1, 1)


def test_a_driver_error_is_told_as_any_other_statements_and_writes_nothing(
    store: Store, database: Database
) -> None:
    info = store.create_session(SessionSpec(name="p", learner="random", seed=3))
    store.append_step(info.id, records(1)[0])
    refused = pytest.raises(StoreError, match="storing a step: the data breaks a constraint")
    with refused, translate_errors("storing a step"), database.engine.begin() as conn:
        ADVANCE_FROM.run(
            conn, {"sid": info.id, "n_steps": 1, "n_interventions": 0, "at": 1, **pending_params(None)}
        )
        INSERT_ONE_STEP.run(conn, row("no-such-session") | {"step": 0})
    assert store.get_session(info.id).step_count == 1  # the counters' move was rolled back with it
