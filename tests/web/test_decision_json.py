"""A decision's answer is written without the models (``app/web/answers.py``), and is byte for byte
what ``DecisionOut`` would write, for every kind of step and proposal."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace
from datetime import datetime, timedelta, timezone
from pathlib import Path

import pytest

from app.domain import Action, Condition, DecisionKind, SessionSpec, WaitReason
from app.live.broker import Broker
from app.live.clock import FakeClock
from app.live.service import LiveService
from app.live.session import Outcome
from app.store import Store, open_database
from app.web.api import decision_json
from app.web.schemas import DecisionOut


@pytest.fixture
def live(tmp_path: Path) -> Iterator[LiveService]:
    db = open_database(f"sqlite:///{tmp_path / 'sparc.db'}")
    db.upgrade()
    service = LiveService(Store(db), Broker(), clock=FakeClock(1_800_000_000.0))
    try:
        yield service
    finally:
        service.stop()
        db.dispose()


def decided(live: LiveService, spec: SessionSpec, answers: list[str | None]) -> list[Outcome]:
    info = live.create(spec)
    outcomes = []
    for answer in answers:
        pending = live.registry.get(info.id).proposal  # type: ignore[union-attr]
        assert pending is not None
        outcomes.append(live.decide(info.id, pending.proposal_id, answer, decided_by="ana"))
    return outcomes


def assert_the_models_bytes(outcomes: list[Outcome]) -> None:
    for outcome in outcomes:
        assert decision_json(outcome) == DecisionOut.of(outcome).model_dump_json()


@pytest.mark.parametrize("learner", ["random", "sparc"])
def test_the_answer_is_the_models_json_for_every_kind_of_step(live: LiveService, learner: str) -> None:
    answers = [None, "waving", "proposition", "encouragement"] * 10  # accepts and overrides
    spec = SessionSpec(name="j", profile="high", learner=learner, seed=3, countdown_s=None)
    outcomes = decided(live, spec, answers)
    assert any(o.next_proposal is not None and o.next_proposal.warnings for o in outcomes)
    assert {o.step.intervened for o in outcomes} == {True, False}
    outcomes.append(replace(outcomes[-1], next_proposal=None))  # as after the last step
    assert_the_models_bytes(outcomes)


def test_a_countdown_a_wizard_session_and_a_time_out(live: LiveService) -> None:
    with_countdown = decided(
        live, SessionSpec(name="c", learner="sparc", seed=4, countdown_s=3.0), [None] * 5
    )
    assert all(o.next_proposal is not None and o.next_proposal.deadline is not None for o in with_countdown)
    wizard = SessionSpec(name="w", learner="random", seed=5, countdown_s=None, condition=Condition.WIZARD)
    chosen = decided(live, wizard, ["waving", "proposition"] * 3)
    assert all(o.step.decision is DecisionKind.CHOSEN for o in chosen)
    assert all(o.next_proposal is not None and o.next_proposal.action is None for o in chosen)
    timed_out = replace(
        with_countdown[-1],
        step=replace(
            with_countdown[-1].step, decision=DecisionKind.TIMED_OUT, decided_by=None, response_time_ms=None
        ),
    )
    assert_the_models_bytes([*with_countdown, *chosen, timed_out])


def test_the_rare_values_are_written_as_the_models_write_them(live: LiveService) -> None:
    base = decided(
        live,
        SessionSpec(name="r", profile="high", learner="random", seed=3, countdown_s=None),
        [None, "waving", "proposition", "encouragement"] * 10,
    )
    outcome = next(o for o in base if o.next_proposal is not None and o.next_proposal.warnings)
    step, nxt = outcome.step, outcome.next_proposal
    assert nxt is not None
    naive = datetime(2026, 12, 22, 15, 0, 0, 123456)  # a naive time is UTC, as the models read it
    other_zone = datetime(2026, 12, 22, 17, 0, tzinfo=timezone(timedelta(hours=2)))  # kept as it is
    variants = [
        replace(outcome, step=replace(step, scores=(math.nan, math.inf, -math.inf))),  # null, as pydantic
        replace(outcome, step=replace(step, confidence=1, response_time_ms=0, window_s=2)),  # ints → floats
        replace(outcome, step=replace(step, decided_at=naive)),
        replace(
            outcome, step=replace(step, excluded=True, exclusion_reason="a typo", excluded_at=other_zone)
        ),
        replace(outcome, step=replace(step, state=(1e-7, 0.5, 1.0), executed_action=Action.PROPOSITION)),
        replace(outcome, next_proposal=replace(nxt, deadline=naive, proposed_at=naive, window_s=3.0)),
        replace(outcome, next_proposal=replace(nxt, scores=(1e-300, 1e300, 0.1), confidence=0)),
        replace(outcome, next_proposal=replace(nxt, warnings=())),
        *(replace(outcome, next_proposal=replace(nxt, waits_because=w)) for w in WaitReason),
        replace(outcome, next_proposal=replace(nxt, waits_because=None, action=None)),
    ]
    assert_the_models_bytes(variants)


def test_an_excluded_steps_repeat_is_answered_with_the_models_bytes(live: LiveService) -> None:
    spec = SessionSpec(name="x", learner="sparc", seed=7, countdown_s=None)
    info = live.create(spec)
    pending = live.proposal(info.id)
    first = live.decide(info.id, pending.proposal_id, "waving", decided_by="ana")
    live.exclude(info.id, first.step.step, "pressed the wrong button")
    repeat = live.decide(info.id, pending.proposal_id, "waving", decided_by="ana")
    assert repeat.step.excluded and repeat.step.exclusion_reason == "pressed the wrong button"
    assert_the_models_bytes([first, repeat])
