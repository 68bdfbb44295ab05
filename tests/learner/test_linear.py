"""The sparc learner's linear path (app/learner/linear.py): a logistic model while new to a child."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from app.learner import make_learner
from app.learner.linear import LinearPath, combine, combined_action, features
from tests.learner.conftest import first_interventions, proposals, round_trip, stream, train

NO_TREE = {"tree_decisions": 0}  # the linear path proposes from the first decision (test_tree.py: the tree)


def test_the_fit_converges_to_the_penalised_optimum(labelled_set) -> None:
    states, labels = labelled_set
    path = LinearPath(ridge=1e-2)
    for _ in range(10):
        path.fit(states, labels, start=0)
    f = features(states)
    z = f @ path.theta
    p = np.exp(z - z.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    onehot = np.eye(3)[labels]
    gradient = f.T @ (p - onehot) + 1e-2 * path.theta
    assert np.abs(gradient).max() < 1e-6
    predicted = np.array([path.probabilities(s).argmax() for s in states])
    # Linear regions: all but the corner where both thresholds are crossed are drawn right.
    assert np.mean(predicted == labels) >= 0.9


def test_a_new_start_fits_from_zero() -> None:
    pairs = stream(60)
    states = np.array([s for s, _ in pairs])
    actions = np.array([a for _, a in pairs])
    warm, cold = LinearPath(1e-4), LinearPath(1e-4)
    warm.fit(states[:30], actions[:30], start=0)
    warm.fit(states[30:], actions[30:], start=30)
    cold.fit(states[30:], actions[30:], start=30)
    assert np.array_equal(warm.theta, cold.theta) and warm.start == 30


def test_where_they_disagree_the_more_confident_proposes() -> None:
    net = [0.5, 0.3, 0.2]  # margin 0.2
    assert combine(net, 0, 0.2, np.array([0.1, 0.8, 0.1]))[1:] == (1, pytest.approx(0.7))
    assert combine(net, 0, 0.2, np.array([0.3, 0.4, 0.3])) == (net, 0, 0.2)  # less sure: the net
    assert combine(net, 0, 0.2, np.array([0.9, 0.05, 0.05])) == (net, 0, 0.2)  # agreeing: the net


def test_the_combined_action_is_combine_s() -> None:
    rng = np.random.default_rng(4)
    for _ in range(200):
        linear = rng.dirichlet(np.ones(3))
        action, confidence = int(rng.integers(3)), float(rng.random())
        assert combined_action(action, confidence, linear) == combine([], action, confidence, linear)[1]


def test_the_networks_learn_exactly_as_without_it() -> None:
    pairs = stream(400, seed=3)
    with_path = make_learner("sparc", seed=4, **NO_TREE)
    without = make_learner("sparc", seed=4, linear_decisions=0, **NO_TREE)
    made_with, made_without = proposals(with_path, pairs), proposals(without, pairs)
    assert torch.equal(with_path.state_dict()["params"], without.state_dict()["params"])
    assert made_with[300:] == made_without[300:]  # after linear_decisions: the networks alone
    assert made_with[:300] != made_without[:300]


def test_it_cuts_the_interventions_of_the_first_steps_through_the_engine() -> None:
    with_path = first_interventions({"linear_decisions": 300, **NO_TREE})
    assert with_path < first_interventions({"linear_decisions": 0, **NO_TREE})


@pytest.mark.parametrize("cut", [1, 25, 150])
def test_a_round_trip_while_it_proposes_continues_bit_for_bit(cut: int) -> None:
    pairs = stream(260, seed=6)
    original = make_learner("sparc", seed=2, batch_size=32, linear_decisions=200, **NO_TREE)
    proposals(original, pairs[:cut])
    restored = make_learner("sparc", seed=0)
    restored.load_state_dict(round_trip(original))
    assert proposals(restored, pairs[cut:]) == proposals(original, pairs[cut:])
    assert original.state_dict()["linear"] == restored.state_dict()["linear"]


def test_after_as_prior_it_starts_again_on_the_new_child(labelled_set) -> None:
    learners = [make_learner("sparc", seed=1, linear_decisions=k, **NO_TREE) for k in (300, 0)]
    for learner in learners:
        train(learner, *labelled_set, passes=1)  # 128 decisions: the linear path was fitted
        learner.as_prior()
    obs = np.array([0.5, 0.9, 0.9], dtype=np.float32)
    # Not yet fitted on the new child: the networks alone propose, not the earlier children's fit.
    assert learners[0].propose(obs) == learners[1].propose(obs)
    learners[0].learn(obs, 2)
    state = learners[0].state_dict()["linear"]
    assert state["start"] == learners[0].prior_decisions == 128
    assert np.abs(np.array(state["theta"])).max() > 0  # fitted afresh on the one new decision


def test_a_state_saved_before_the_linear_path_loads_with_an_empty_one() -> None:
    learner = make_learner("sparc", seed=1)
    proposals(learner, stream(20))
    state = learner.state_dict()
    del state["linear"]
    restored = make_learner("sparc", seed=1)
    restored.load_state_dict(state)
    assert restored.state_dict()["linear"] == {"theta": np.zeros((4, 3)).tolist(), "start": 0}


@pytest.mark.parametrize(("field", "value"), [("linear_decisions", -1), ("linear_ridge", 0.0)])
def test_bad_linear_settings_are_refused(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        make_learner("sparc", **{field: value})
