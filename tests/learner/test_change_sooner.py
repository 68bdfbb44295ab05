"""A change seen sooner (confident surprises) and learnt faster (the boost after it)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from app.engine import run
from app.learner import make_learner
from app.learner.sparc import SparcLearner
from app.sim import ChildEnv, ProfileChange, get_profile
from app.supervisor import FollowingSupervisor
from tests.learner.conftest import proposals, round_trip


def settled_learner(**config) -> SparcLearner:
    """A learner supervised for 400 steps on the low child (settled: no change detected)."""
    learner = make_learner("sparc", seed=0, **config)
    assert isinstance(learner, SparcLearner)
    env = ChildEnv("low")
    run(env, learner, FollowingSupervisor(env), 400, seed=0)
    assert learner.changes == 0
    return learner


def confident_surprise(learner: SparcLearner, seed: int, band: tuple[float, float] = (0.999, 2.0)) -> None:
    """Propose and learn once: a state the learner is sure of (confidence in ``band``), and
    another action ran."""
    rng = np.random.default_rng(seed)
    while True:
        proposal = learner.propose(obs := rng.random(3, dtype=np.float32))
        if band[0] <= proposal.confidence < band[1]:
            break
    learner.learn(obs, (int(proposal.action) + 1) % 3)


def test_two_confident_surprises_after_a_settled_spell_are_a_change():
    learner = settled_learner(change_confident_surprises=2)
    confident_surprise(learner, 1)
    assert learner.changes == 0  # one alone is not enough
    confident_surprise(learner, 2)
    assert learner.changes == 1 and learner.prior_decisions == learner.decisions - 2


def test_without_the_confident_rule_two_such_surprises_are_not_a_change():
    learner = settled_learner(change_confident_surprises=0)
    confident_surprise(learner, 1)
    confident_surprise(learner, 2)
    assert learner.changes == 0


@pytest.mark.parametrize(("bar", "changes"), [(0.99, 0), (0.9, 1)])
def test_only_surprises_at_or_above_the_confidence_bar_count(bar: float, changes: int):
    learner = settled_learner(change_confident_surprises=2, change_confident=bar)
    confident_surprise(learner, 1, (0.9, 0.99))
    confident_surprise(learner, 2, (0.9, 0.99))
    assert learner.changes == changes


def test_the_boost_updates_after_every_decision_for_a_while_then_every_second():
    # The networks alone propose after the change (no tree, no linear path), so that its own proposals
    # never surprise them.
    learner = settled_learner(
        change_confident_surprises=2, boost=30, change_linear_decisions=0, tree_decisions=0
    )
    confident_surprise(learner, 1)
    confident_surprise(learner, 2)
    assert learner.changes == 1
    # Decisions the learner agrees with (its own proposals) get only regular rounds.
    rng = np.random.default_rng(5)
    counts = []
    for _ in range(60):
        obs = rng.random(3, dtype=np.float32)
        before = learner.updates
        learner.learn(obs, int(learner.propose(obs).action))
        counts.append(learner.updates - before)
    assert counts[:29] == [1] * 29  # the boost: 30 decisions from the one that showed the change
    assert counts[29:] in ([0, 1] * 15 + [0], [1, 0] * 15 + [1])  # then a round every second one


@pytest.mark.parametrize("cut", [505, 700])
def test_a_round_trip_across_a_confident_change_and_its_boost_is_bit_for_bit(cut: int):
    config = {"change_confident_surprises": 2, "boost": 200, "change_inputs": 1}
    env = ChildEnv("low", change=ProfileChange(400, get_profile("high")))
    original = make_learner("sparc", seed=5, **config)
    records = run(env, original, FollowingSupervisor(env), cut, seed=0)
    assert original.changes == 1  # type: ignore[attr-defined]
    restored = make_learner("sparc", seed=9)
    restored.load_state_dict(round_trip(original))
    later = [(np.asarray(r.state, dtype=np.float32), int(r.executed_action)) for r in records[::-1][:150]]
    assert proposals(restored, later) == proposals(original, later)
    saved, again = original.state_dict(), restored.state_dict()
    assert torch.equal(saved["params"], again["params"]) and saved["change"] == again["change"]


def test_a_state_saved_before_the_confident_rule_loads():
    learner = settled_learner(change_confident_surprises=2)
    state = learner.state_dict()
    del state["change"]["confident"]
    restored = make_learner("sparc", seed=1)
    restored.load_state_dict(state)
    obs = np.array([0.5, 0.5, 0.5], dtype=np.float32)
    assert restored.propose(obs) == learner.propose(obs)


@pytest.mark.parametrize(("field", "value"), [("change_confident", 1.5), ("boost", -1)])
def test_bad_knobs_are_refused(field: str, value: object):
    with pytest.raises(ValueError, match=field):
        make_learner("sparc", **{field: value})
