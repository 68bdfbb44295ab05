"""Coaching: the expert's choice per step, the quality of each decision, the scorecard, the map."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.domain import Action, DecisionKind, DecisionQuality, SessionSpec
from app.engine import StepRecord, run
from app.learner import make_learner
from app.sessions.build import build_interaction
from app.sessions.coaching import (
    coach,
    expert_action,
    expert_run,
    explain,
    policy,
    quality,
    quality_of,
    robot_agreement,
    scorecard,
    session_scorecard,
    state_grid,
)
from app.sim import ChildEnv
from app.store import Store
from app.supervisor import ImperfectSupervisor, ScriptedSupervisor

HIGH = SessionSpec(name="c", profile="high", learner="sparc", seed=4)


def step(
    proposed: Action, executed: Action, state: tuple[float, float, float] = (0.3, 0.5, 0.5)
) -> StepRecord:
    kind = DecisionKind.ACCEPTED if proposed == executed else DecisionKind.OVERRIDDEN
    return StepRecord(
        0, state, proposed, (0.0, 0.0, 0.0), 0.5, kind, executed, executed, proposed != executed, state
    )


@pytest.mark.parametrize(
    ("proposed", "executed", "expected"),
    [
        (Action.WAVING, Action.WAVING, DecisionQuality.RIGHT),  # accepted the right proposal
        (Action.PROPOSITION, Action.WAVING, DecisionQuality.RIGHT),  # overrode a wrong one with the right one
        (Action.PROPOSITION, Action.PROPOSITION, DecisionQuality.ACCEPTED_WRONG),
        (Action.WAVING, Action.PROPOSITION, DecisionQuality.OVERRODE_RIGHT),
        (Action.PROPOSITION, Action.ENCOURAGEMENT, DecisionQuality.CHOSE_WRONG),
    ],
)
def test_each_decision_against_the_expert(
    proposed: Action, executed: Action, expected: DecisionQuality
) -> None:
    assert quality(step(proposed, executed), Action.WAVING) is expected


def test_the_expert_is_the_childs_rule_and_says_which_side_of_a_threshold() -> None:
    # 0.599 shows as "0.60" with two decimals; the words must put it below 0.6.
    just_below = step(Action.PROPOSITION, Action.PROPOSITION, state=(0.3, 0.8, 0.599))
    coached = coach([just_below], HIGH)[0]
    assert coached.expert_action is Action.ENCOURAGEMENT and coached.quality is DecisionQuality.ACCEPTED_WRONG
    assert explain(coached, HIGH) == "The expert would have encouraged: motivation 0.599 is below 0.6."
    at = coach([step(Action.PROPOSITION, Action.PROPOSITION, state=(0.3, 0.6, 0.6))], HIGH)[0]
    assert at.quality is DecisionQuality.RIGHT and explain(at, HIGH).startswith(
        "Right: the expert would have proposed"
    )
    assert (
        expert_action(
            (0.3, 0.5, 0.7),
            SessionSpec(name="c", profile="custom", motivation_threshold=0.7, engagement_threshold=0.55),
        )
        is Action.WAVING
    )


def supervised(supervisor: object, spec: SessionSpec = HIGH, steps: int = 400) -> list[StepRecord]:
    interaction = build_interaction(spec)
    return run(interaction.env, interaction.learner, supervisor, steps, seed=spec.seed)  # type: ignore[arg-type]


def test_the_scorecard_separates_a_perfect_a_careless_and_a_biased_supervisor() -> None:
    m, e = HIGH.thresholds
    perfect = supervised(ScriptedSupervisor(m, e))
    careless = supervised(ImperfectSupervisor(ScriptedSupervisor(m, e), wrong_p=0.1, seed=1))
    biased = supervised(ScriptedSupervisor(m + 0.1, e))  # motivation threshold off by 0.1
    cards = [scorecard(r, HIGH) for r in (perfect, careless, biased)]
    assert cards[0].agreement == 1.0 and all(not steps for steps in cards[0].errors.values())
    assert 0.8 < cards[1].agreement < 0.97  # about one decision in ten is wrong
    # Its errors are where what ran is not the expert's, each of the kind its three actions say
    # (which kinds occur depends on the learner: a learner that seldom errs leaves few chances to
    # override a wrong proposal with another wrong action, so no kind but the commonest is required).
    assert cards[1].errors[DecisionQuality.OVERRODE_RIGHT]
    for kind, steps in cards[1].errors.items():
        for s in steps:
            record = careless[s]
            expert = expert_action(record.state, HIGH)
            assert quality_of(record.proposed_action, record.executed_action, expert) is kind
    missed = [r.step for r in careless if r.executed_action != expert_action(r.state, HIGH)]
    assert sorted(s for steps in cards[1].errors.values() for s in steps) == missed
    # The biased one is wrong exactly where its threshold and the child's disagree.
    wrong = {s for steps in cards[2].errors.values() for s in steps}
    assert cards[2].agreement < 1.0 and wrong
    assert all(m <= biased[s].state[2] < m + 0.1 for s in wrong)
    assert cards[2].agreement_early is not None and cards[2].agreement_late is not None


def test_the_expert_run_is_the_same_child_and_deterministic() -> None:
    first = expert_run(build_interaction(HIGH), HIGH, 200)
    again = expert_run(build_interaction(HIGH), HIGH, 200)
    assert [r.executed_action for r in first] == [r.executed_action for r in again]
    start = tuple(float(v) for v in build_interaction(HIGH).observation)
    assert first[0].state == start  # the session's own child, from the same seed
    assert all(quality(r, expert_action(r.state, HIGH)) is DecisionQuality.RIGHT for r in first)


def test_the_robots_agreement_and_the_policy_leave_the_learner_as_it_was() -> None:
    learner = make_learner("sparc", seed=2)
    run(ChildEnv("high"), learner, ScriptedSupervisor(0.6, 0.6), 600, seed=2)
    state = learner.state_dict()
    assert robot_agreement(learner, HIGH) > 0.9
    assert robot_agreement(make_learner("random", seed=0), HIGH) < 0.5
    np.testing.assert_array_equal(policy(learner, state_grid(0.5, 5)), policy(learner, state_grid(0.5, 5)))
    after = learner.state_dict()
    assert all(
        np.array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(
            (state["params"], state["generator"]), (after["params"], after["generator"]), strict=True
        )
    )


def test_a_stored_session_gets_a_scorecard_and_a_report(
    store: Store, tmp_path: Path, database_url: str
) -> None:
    from tests.sessions.helpers import run_session

    info, records = run_session(store, SessionSpec(name="Ada", learner="sparc", seed=3), 150)
    card = session_scorecard(store, info.id)
    assert card.steps == 150 and card.expert_final_performance is not None
    assert card.robot_agreement is not None and 0 <= card.robot_agreement <= 1
    wrong = sum(len(v) for v in card.errors.values())
    assert wrong == sum(s.quality is not DecisionQuality.RIGHT for s in coach(records, info.spec)) > 0
    out = tmp_path / "report"
    assert main(["report", info.id, "--db", database_url, "--out", str(out)]) == 0
    text = (out / "scorecard.md").read_text()
    assert "agreement with the expert" in text and "a real child has no such rule" in text
    assert (out / "policy-map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["report", "ghost", "--db", database_url]) == 2
