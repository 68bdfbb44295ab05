"""Storage of coaching: coach mode per session, the expert's choice per step (stored as the
sessions layer gives it; derived by it for steps stored without), and the export's
``decision_quality`` column."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from sqlalchemy import text

from app.domain import Action, DecisionQuality, InvalidSpec, SessionSpec
from app.sessions.coaching import coach, expert_action, expert_actions
from app.sessions.codebook import STEP_COLUMNS
from app.sessions.export import export_bytes
from app.store import Store, open_database
from app.store.database import alembic_config
from tests.sessions.helpers import run_session


def test_coach_mode_round_trips_and_is_off_by_default(store: Store) -> None:
    on = store.create_session(SessionSpec(name="c", coach=True))
    off = store.create_session(SessionSpec(name="d"))
    assert store.get_session(on.id).spec.coach is True
    assert store.get_session(off.id).spec.coach is False


def test_a_coach_that_is_not_a_boolean_is_refused() -> None:
    with pytest.raises(InvalidSpec, match="coach must be a valid boolean, got 'yes'"):
        SessionSpec(name="c", coach="yes").validate()  # type: ignore[arg-type]


@pytest.mark.parametrize("live", [True, False])
def test_the_expert_choice_is_stored_with_each_step(store: Store, live: bool) -> None:
    spec = SessionSpec(name="e", profile="asymmetric", learner="random", seed=4)  # type: ignore[arg-type]
    info, records = run_session(store, spec, 30, live=live)
    stored = [r[0] for r in store.step_columns(info.id, ["expert_action"])]
    expected = [int(expert_action(r.state, spec)) for r in records]
    assert stored == expected and len(set(expected)) > 1  # the child's rule, several actions
    assert store.expert_actions(info.id) == [Action(a) for a in expected]


def test_old_steps_get_the_expert_choice_derived_on_read(store: Store) -> None:
    spec = SessionSpec(name="o", learner="random", seed=2)
    info, records = run_session(store, spec, 25, live=False)
    with store.db.writer.begin() as conn:  # as a session stored before 0004 looks
        conn.execute(text("UPDATE steps SET expert_action = NULL WHERE session_id = :id"), {"id": info.id})
    assert store.step_columns(info.id, ["expert_action"]) == [(None,)] * 25
    assert store.expert_actions(info.id) == [None] * 25  # the store says what it holds
    derived = expert_actions(spec, [r.state for r in records], store.expert_actions(info.id))
    assert derived == [expert_action(r.state, spec) for r in records]
    assert [s.quality for s in coach(records, spec, store.expert_actions(info.id))] == [
        s.quality for s in coach(records, spec)
    ]


def test_the_export_carries_the_expert_choice_and_the_decision_quality(store: Store) -> None:
    spec = SessionSpec(name="x", learner="random", seed=7, coach=True)
    info, records = run_session(store, spec, 40, live=False)
    with store.db.writer.begin() as conn:  # half of the steps stored before coaching
        conn.execute(text("UPDATE steps SET expert_action = NULL WHERE step < 20"))
    expected = [s.quality.value for s in coach(records, spec)]
    assert set(expected) >= {DecisionQuality.RIGHT.value, DecisionQuality.ACCEPTED_WRONG.value}
    rows = json.loads(export_bytes(store, [info.id], "json")[0])
    assert [r["decision_quality"] for r in rows] == expected
    assert [r["expert_action"] for r in rows] == [expert_action(r.state, spec).label for r in records]
    assert {r["coach"] for r in rows} == {True}
    table = pq.read_table(io.BytesIO(export_bytes(store, [info.id], "parquet")[0]))
    assert table.column("decision_quality").to_pylist() == expected
    levels = json.loads(table.schema.field("decision_quality").metadata[b"levels"])
    assert levels == list(DecisionQuality.values())
    csv = export_bytes(store, [info.id], "csv")[0].decode().splitlines()
    header = [h.strip('"') for h in csv[0].split(",")]
    assert "decision_quality" in header and "expert_action" in header and len(csv) == 41


def test_the_derived_column_is_the_last_step_column() -> None:
    assert [c.name for c in STEP_COLUMNS if c.derived] == ["decision_quality"]
    assert STEP_COLUMNS[-1].name == "decision_quality"


def test_a_database_of_0003_upgrades_and_its_sessions_are_coached(tmp_path: Path) -> None:
    from alembic import command

    db = open_database(f"sqlite:///{tmp_path / 'old.db'}")
    db.upgrade()
    store = Store(db)
    spec = SessionSpec(name="old", learner="random", seed=5)
    info, records = run_session(store, spec, 12, live=True)
    with db.writer.connect() as conn:
        conn.connection.driver_connection.execute("PRAGMA foreign_keys = OFF")  # type: ignore[union-attr]
        cfg = alembic_config()
        cfg.attributes["connection"] = conn
        command.downgrade(cfg, "0003_supervision")
        conn.commit()
        conn.connection.driver_connection.execute("PRAGMA foreign_keys = ON")  # type: ignore[union-attr]
    assert db.current_revision() == "0003_supervision"
    db.upgrade()
    assert store.get_session(info.id).spec.coach is False
    assert store.step_columns(info.id, ["expert_action"]) == [(None,)] * 12
    derived = expert_actions(spec, [r.state for r in records], store.expert_actions(info.id))
    assert derived == [expert_action(r.state, spec) for r in records]
    assert store.steps(info.id) == records
    store.close()
