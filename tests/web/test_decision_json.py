"""A decision's answer is written without the combined model, and is byte for byte what it would write."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from app.domain import SessionSpec
from app.live.broker import Broker
from app.live.service import LiveService
from app.live.session import Outcome
from app.store import Store, open_database
from app.web.api import decision_json
from app.web.schemas import DecisionOut


@pytest.mark.parametrize("learner", ["random", "sparc"])
def test_the_answer_is_the_models_json_for_every_kind_of_step(tmp_path: Path, learner: str) -> None:
    db = open_database(f"sqlite:///{tmp_path / 'sparc.db'}")
    db.upgrade()
    live = LiveService(Store(db), Broker())
    try:
        info = live.create(SessionSpec(name="j", profile="high", learner=learner, seed=3, countdown_s=None))
        answers = [None, "waving", "proposition", "encouragement"] * 10  # accepts and overrides
        outcomes: list[Outcome] = []
        for answer in answers:
            pending = live.registry.get(info.id).proposal  # type: ignore[union-attr]
            assert pending is not None
            outcomes.append(live.decide(info.id, pending.proposal_id, answer, decided_by="ana"))
        assert any(o.next_proposal is not None and o.next_proposal.warnings for o in outcomes)
        assert {o.step.intervened for o in outcomes} == {True, False}
        outcomes.append(replace(outcomes[-1], next_proposal=None))  # as after the last step
        for outcome in outcomes:
            assert decision_json(outcome) == DecisionOut.of(outcome).model_dump_json()
    finally:
        live.stop()
        db.dispose()
