"""What the learners can forget (docs/supervision.md), and the space warnings compare states in."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from app.learner import make_learner
from app.learner.base import Forgets, Standardises
from app.learner.settings import SparcConfig
from tests.learner.conftest import accuracy, proposals, round_trip, rule, stream


def test_only_the_sparc_learner_forgets_and_standardises() -> None:
    assert isinstance(make_learner("sparc", seed=0), Forgets)
    assert isinstance(make_learner("sparc", seed=0), Standardises)
    for name in ("paper", "random"):
        assert not isinstance(make_learner(name, seed=0), Forgets)


def test_forget_drops_the_decision_from_the_replay_and_relearns() -> None:
    learner = make_learner("sparc", seed=3)
    pairs = stream(60)
    proposals(learner, pairs)
    before = learner.state_dict()
    obs, action = pairs[20]
    assert learner.forget(obs, action)
    after = learner.state_dict()
    kept = [a for i, (_o, a) in enumerate(pairs) if i != 20]
    assert after["replay"]["actions"].tolist() == kept
    assert torch.equal(
        after["replay"]["obs"], torch.from_numpy(np.stack([o for i, (o, _a) in enumerate(pairs) if i != 20]))
    )
    assert after["adam"]["step"] == before["adam"]["step"] + SparcConfig().forget_updates
    assert not torch.equal(after["params"], before["params"])
    assert after["inputs"] == before["inputs"]  # the state was visited; only its label goes


def test_forget_finds_nothing_for_a_decision_it_never_kept() -> None:
    learner = make_learner("sparc", seed=3)
    pairs = stream(30)
    proposals(learner, pairs)
    params = learner.state_dict()["params"]
    obs, action = pairs[4]
    assert not learner.forget(obs, (action + 1) % 3)  # another label
    assert not learner.forget(np.array([0.123, 0.456, 0.789], dtype=np.float32), action)
    assert torch.equal(learner.state_dict()["params"], params)  # nothing changed
    with pytest.raises(ValueError, match="executed_action must be 0..2"):
        learner.forget(obs, 3)


def test_forget_with_no_relearning_only_drops() -> None:
    learner = make_learner("sparc", seed=3)
    pairs = stream(30)
    proposals(learner, pairs)
    params = learner.state_dict()["params"].clone()
    assert learner.forget(*pairs[-1], relearn=0)
    assert torch.equal(learner.state_dict()["params"], params)
    assert learner.decisions == 29


def test_prior_decisions_are_never_forgotten() -> None:
    learner = make_learner("sparc", seed=3)
    pairs = stream(40)
    proposals(learner, pairs)
    learner.as_prior()
    assert not learner.forget(*pairs[10])
    assert learner.decisions == 40 and learner.prior_decisions == 40


def test_forgetting_wrong_labels_mends_what_they_taught() -> None:
    states = np.random.default_rng(0).random((400, 3), dtype=np.float32)
    labels = np.array([rule(s) for s in states])
    noisy = [
        (s, (y + 1) % 3) if i % 5 == 0 else (s, int(y))
        for i, (s, y) in enumerate(zip(states, labels, strict=True))
    ]
    then = list(zip(states[:100], labels[:100].tolist(), strict=True))
    scores = {}
    for forget in (False, True):
        taught = make_learner("sparc", seed=1)
        proposals(taught, noisy)
        if forget:
            assert all(taught.forget(obs, action) for i, (obs, action) in enumerate(noisy) if i % 5 == 0)
        proposals(taught, then)  # the same further teaching either way
        scores[forget] = accuracy(taught, states, labels)
    assert scores[True] > scores[False]


def test_after_forgetting_a_round_trip_continues_bit_for_bit() -> None:
    pairs = stream(120)
    original = make_learner("sparc", seed=5, batch_size=32)
    proposals(original, pairs[:80])
    original.forget(*pairs[30])
    restored = make_learner("sparc", seed=99)
    restored.load_state_dict(round_trip(original))
    assert proposals(restored, pairs[80:]) == proposals(original, pairs[80:])
    assert torch.equal(original.state_dict()["params"], restored.state_dict()["params"])


def test_standardise_is_what_the_network_sees() -> None:
    learner = make_learner("sparc", seed=0)
    proposals(learner, stream(50))
    states = np.random.default_rng(2).random((7, 3), dtype=np.float32)
    expected = learner.inputs(torch.from_numpy(states)).double().numpy()
    assert np.allclose(learner.standardise(states), expected, atol=1e-6)
    spread = learner.standardise(np.stack([o for o, _ in stream(50)]))
    assert np.allclose(spread.std(axis=0), 1.0, atol=0.05)  # one unit: one standard deviation
    plain = make_learner("sparc", seed=0, normalise=False)
    assert np.array_equal(plain.standardise(states), states.astype(np.float64))
