"""The scikit-learn learners of the comparison: protocol, learning, resume bit for bit, bad config."""

from __future__ import annotations

import numpy as np
import pytest

from app.learner import make_learner
from tests.learner.conftest import accuracy, proposals, round_trip, stream, train

KINDS = ["knn", "logreg", "gp"]


@pytest.mark.parametrize("name", KINDS)
def test_it_learns_a_fixed_labelled_set(name: str, labelled_set) -> None:
    states, labels = labelled_set
    learner = make_learner(name, seed=0)
    train(learner, states, labels, passes=1)
    assert accuracy(learner, states, labels) >= (0.85 if name == "logreg" else 0.9)


@pytest.mark.parametrize("name", KINDS)
def test_proposals_are_in_range(name: str) -> None:
    learner = make_learner(name, seed=0)
    for obs, action in stream(40):
        p = learner.propose(obs)
        assert len(p.scores) == 3 and all(-1 <= s <= 1 for s in p.scores) and 0 <= p.confidence <= 1
        learner.learn(obs, action)


@pytest.mark.parametrize("name", KINDS)
@pytest.mark.parametrize("cut", [0, 3, 77])
def test_a_state_dict_round_trip_continues_bit_for_bit(name: str, cut: int) -> None:
    pairs = stream(120)
    original = make_learner(name, seed=1)
    proposals(original, pairs[:cut])
    restored = make_learner(name, seed=2)
    restored.load_state_dict(round_trip(original))
    assert proposals(restored, pairs[cut:]) == proposals(original, pairs[cut:])


def test_logistic_regression_weights_the_recent_decisions_to_their_share() -> None:
    learner = make_learner("logreg", recent_window=100, recent_share=0.5)
    w = learner._weights(400)  # type: ignore[attr-defined]
    assert w[-100:].sum() == pytest.approx(w[:-100].sum())


@pytest.mark.parametrize(("field", "value"), [("neighbours", 0), ("C", -1.0), ("recent_share", 1.0)])
def test_bad_config_is_refused(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        make_learner("knn", **{field: value})


def test_load_refuses_another_learners_state() -> None:
    state = make_learner("knn").state_dict()
    with pytest.raises(ValueError, match="not a gp learner's state"):
        make_learner("gp").load_state_dict(state)
    assert np.asarray(state["actions"]).size == 0
