"""The paper's learner: the 3-9-3 MLP, one backpropagation step per decision."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from app.learner import make_learner
from app.learner.base import targets
from app.learner.paper import PaperConfig, PaperLearner
from tests.learner.conftest import accuracy, proposals, round_trip, stream, train


def test_the_network_is_3_9_3() -> None:
    learner = PaperLearner()
    shapes = {k: tuple(v.shape) for k, v in learner.net.state_dict().items()}
    assert shapes == {"fc1.weight": (9, 3), "fc1.bias": (9,), "fc2.weight": (3, 9), "fc2.bias": (3,)}


def test_it_learns_a_fixed_labelled_set(labelled_set) -> None:
    states, labels = labelled_set
    learner = make_learner("paper", seed=0)
    before = accuracy(learner, states, labels)
    train(learner, states, labels, passes=40)
    assert accuracy(learner, states, labels) >= 0.95
    assert before < 0.8


def test_the_hand_written_step_is_sgd_on_mse() -> None:
    learner = PaperLearner(PaperConfig(learning_rate=0.5), seed=3)
    reference = copy.deepcopy(learner.net).requires_grad_(True)
    optimiser = torch.optim.SGD(reference.parameters(), lr=0.5)
    for obs, action in stream(50):
        learner.propose(obs)  # the cached forward pass must give the same step
        learner.learn(obs, action)
        optimiser.zero_grad()
        outputs = reference(torch.from_numpy(obs * 2 - 1))  # inputs centred to [-1, 1]
        loss = torch.nn.functional.mse_loss(outputs, torch.from_numpy(targets(action)))
        loss.backward()
        optimiser.step()
    for ours, theirs in zip(learner.net.parameters(), reference.parameters(), strict=True):
        torch.testing.assert_close(ours, theirs.detach(), rtol=1e-5, atol=1e-5)


def test_one_update_moves_the_outputs_towards_the_targets() -> None:
    learner = make_learner("paper", seed=0)
    obs = np.array([0.3, 0.4, 0.5], dtype=np.float32)
    before = np.array(learner.propose(obs).scores)
    learner.learn(obs, 1)
    after = np.array(learner.propose(obs).scores)
    assert np.sum((after - targets(1)) ** 2) < np.sum((before - targets(1)) ** 2)


def test_proposals_are_winner_takes_all_with_confidence_in_0_1() -> None:
    learner = make_learner("paper", seed=0)
    for proposal in proposals(learner, stream(200)):
        assert len(proposal.scores) == 3
        assert all(isinstance(s, float) and -1.0 <= s <= 1.0 for s in proposal.scores)
        assert proposal.action == int(np.argmax(proposal.scores))
        assert 0.0 <= proposal.confidence <= 1.0
        ranked = sorted(proposal.scores, reverse=True)
        assert proposal.confidence == pytest.approx((ranked[0] - ranked[1]) / 2)


def test_the_same_seed_gives_identical_learners_and_other_seeds_differ() -> None:
    pairs = stream(100)
    a = proposals(make_learner("paper", seed=7), pairs)
    b = proposals(make_learner("paper", seed=7), pairs)
    c = proposals(make_learner("paper", seed=8), pairs)
    assert a == b
    assert [p.scores for p in a] != [p.scores for p in c]


def test_it_never_touches_torchs_global_rng() -> None:
    before = torch.random.get_rng_state()
    proposals(make_learner("paper", seed=1), stream(20))
    assert torch.equal(before, torch.random.get_rng_state())


def test_a_state_dict_round_trip_mid_run_continues_bit_for_bit() -> None:
    pairs = stream(300)
    original = make_learner("paper", seed=5)
    proposals(original, pairs[:150])
    restored = make_learner("paper", seed=99)
    restored.load_state_dict(round_trip(original))
    assert proposals(restored, pairs[150:]) == proposals(original, pairs[150:])
    for key, value in original.state_dict()["net"].items():
        assert torch.equal(value, restored.state_dict()["net"][key])
    assert restored.state_dict()["updates"] == original.state_dict()["updates"] == 300


def test_the_state_dict_is_a_copy() -> None:
    learner = make_learner("paper", seed=0)
    saved = learner.state_dict()
    proposals(learner, stream(10))
    fresh = make_learner("paper", seed=0)
    assert all(torch.equal(v, fresh.state_dict()["net"][k]) for k, v in saved["net"].items())


def test_load_refuses_another_learners_state() -> None:
    with pytest.raises(ValueError, match="not a paper learner"):
        make_learner("paper").load_state_dict(make_learner("random").state_dict())


@pytest.mark.parametrize("field, value", [("hidden", 0), ("learning_rate", -1.0), ("init_scale", "x")])
def test_bad_config_is_refused(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        PaperConfig(**{field: value})  # type: ignore[arg-type]


def test_bad_observations_are_refused() -> None:
    with pytest.raises(ValueError, match="3 values"):
        make_learner("paper").propose(np.zeros(4, dtype=np.float32))


def test_raw_inputs_are_an_option() -> None:
    centred, raw = PaperLearner(seed=0), PaperLearner(PaperConfig(centre_inputs=False), seed=0)
    obs = np.array([0.5, 0.5, 0.5], dtype=np.float32)  # centred: all zeros, the output is the biases'
    zero = torch.tanh(centred.net.fc2(torch.tanh(centred.net.fc1.bias))).tolist()
    assert centred.propose(obs).scores == pytest.approx(tuple(zero))
    assert raw.propose(obs).scores != centred.propose(obs).scores


def test_through_the_engine_its_intervention_rate_falls() -> None:
    from app.engine import run
    from app.sim.child import ChildEnv
    from app.supervisor import ScriptedSupervisor

    records = run(ChildEnv("high"), make_learner("paper", seed=0), ScriptedSupervisor(0.6, 0.6), 1000, 0)
    interventions = np.array([r.intervened for r in records])
    assert interventions[-200:].mean() < interventions[:100].mean() - 0.15
