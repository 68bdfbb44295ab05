"""The sparc learner: an ensemble of MLPs, Adam, replay of every past decision."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from app.learner import make_learner
from app.learner.sparc import Ensemble, SparcConfig, SparcLearner
from tests.learner.conftest import accuracy, proposals, round_trip, stream, train


def test_it_learns_a_fixed_labelled_set(labelled_set) -> None:
    states, labels = labelled_set
    learner = make_learner("sparc", seed=0)
    before = accuracy(learner, states, labels)
    train(learner, states, labels, passes=3)
    assert accuracy(learner, states, labels) >= 0.97
    assert before < 0.8


def test_it_learns_online_from_a_stream_with_few_mistakes() -> None:
    pairs = stream(600, seed=2)
    made = proposals(make_learner("sparc", seed=0), pairs)
    late_mistakes = sum(p.action != a for p, (_obs, a) in zip(made[-200:], pairs[-200:], strict=True))
    assert late_mistakes <= 10  # uniform states over the cube: ~5% of them lie near a boundary


def test_the_hand_written_backward_pass_matches_autograd() -> None:
    net = Ensemble(members=3, hidden=7)
    net.initialise(1.0, torch.Generator().manual_seed(0))
    g = torch.Generator().manual_seed(1)
    x = torch.rand((3, 11, 3), generator=g)
    onehot = torch.eye(3)[torch.randint(0, 3, (3, 11), generator=g)]
    with torch.no_grad():
        net.backward(x, onehot)
    flat = net.flat.clone().requires_grad_(True)
    views = net._views(flat)
    h = torch.relu(torch.baddbmm(views["b1"], x, views["w1"]))
    logits = torch.baddbmm(views["b2"], h, views["w2"])
    loss = -(torch.log_softmax(logits, dim=2) * onehot).sum()
    loss.backward()
    assert flat.grad is not None
    torch.testing.assert_close(net.grad, flat.grad, rtol=1e-5, atol=1e-6)


def test_the_update_is_torchs_adam() -> None:
    learner = SparcLearner(SparcConfig(members=2, hidden=5, batch_size=8), seed=0)
    flat = learner.net.flat.clone().requires_grad_(True)
    optimiser = torch.optim.Adam([flat], lr=learner.config.learning_rate)
    for obs, action in stream(30):
        learner._store(torch.from_numpy(obs), action)
        state = learner._generator.get_state()
        with torch.no_grad():
            x, onehot = learner._minibatch()
        learner._generator.set_state(state)  # the same draw again for _update
        with torch.no_grad():
            learner._update()
        optimiser.zero_grad()
        views = learner.net._views(flat)
        h = torch.relu(torch.baddbmm(views["b1"], x, views["w1"]))
        loss = -(torch.log_softmax(torch.baddbmm(views["b2"], h, views["w2"]), dim=2) * onehot).sum()
        loss.backward()
        optimiser.step()
        torch.testing.assert_close(learner.net.flat, flat.detach(), rtol=1e-5, atol=1e-6)


def test_proposals_have_three_scores_in_range_and_confidence_in_0_1() -> None:
    learner = make_learner("sparc", seed=0)
    for proposal in proposals(learner, stream(200)):
        assert len(proposal.scores) == 3
        assert all(isinstance(s, float) and -1.0 <= s <= 1.0 for s in proposal.scores)
        assert proposal.action == int(np.argmax(proposal.scores))
        assert isinstance(proposal.confidence, float) and 0.0 <= proposal.confidence <= 1.0


def test_confidence_is_high_inside_a_region_and_low_on_a_boundary(labelled_set) -> None:
    learner = make_learner("sparc", seed=0)
    untaught = learner.propose(np.array([0.5, 0.9, 0.9], dtype=np.float32)).confidence
    train(learner, *labelled_set, passes=3)
    inside = learner.propose(np.array([0.5, 0.9, 0.9], dtype=np.float32)).confidence
    boundary = learner.propose(np.array([0.5, 0.9, 0.5], dtype=np.float32)).confidence
    assert inside > 0.9 > untaught
    assert boundary < inside - 0.1


def test_the_same_seed_gives_identical_learners_and_other_seeds_differ() -> None:
    pairs = stream(150)
    a = proposals(make_learner("sparc", seed=7), pairs)
    b = proposals(make_learner("sparc", seed=7), pairs)
    c = proposals(make_learner("sparc", seed=8), pairs)
    assert a == b
    assert [p.scores for p in a] != [p.scores for p in c]


def test_it_never_touches_torchs_global_rng() -> None:
    before = torch.random.get_rng_state()
    proposals(make_learner("sparc", seed=1), stream(100))
    assert torch.equal(before, torch.random.get_rng_state())


@pytest.mark.parametrize("cut", [0, 10, 64, 200])
def test_a_state_dict_round_trip_mid_run_continues_bit_for_bit(cut: int) -> None:
    pairs = stream(300)
    original = make_learner("sparc", seed=5, batch_size=32)
    proposals(original, pairs[:cut])
    restored = make_learner("sparc", seed=99)
    restored.load_state_dict(round_trip(original))
    assert proposals(restored, pairs[cut:]) == proposals(original, pairs[cut:])
    saved, again = original.state_dict(), restored.state_dict()
    assert torch.equal(saved["params"], again["params"])
    assert torch.equal(saved["adam"]["v"], again["adam"]["v"])
    assert torch.equal(saved["replay"]["obs"], again["replay"]["obs"])
    assert saved["adam"]["step"] == again["adam"]["step"] and saved["inputs"] == again["inputs"]


def test_the_replay_keeps_every_decision() -> None:
    learner = make_learner("sparc", seed=0)
    pairs = stream(700)
    proposals(learner, pairs)
    replay = learner.state_dict()["replay"]
    assert torch.equal(replay["obs"], torch.from_numpy(np.stack([obs for obs, _ in pairs])))
    assert replay["actions"].tolist() == [a for _, a in pairs]


def test_it_works_without_input_normalisation() -> None:
    learner = make_learner("sparc", seed=0, normalise=False)
    proposals(learner, stream(50))
    restored = make_learner("sparc", normalise=False)
    restored.load_state_dict(round_trip(learner))
    assert proposals(restored, stream(20, seed=3)) == proposals(learner, stream(20, seed=3))


def test_load_refuses_another_learners_state() -> None:
    with pytest.raises(ValueError, match="not a sparc learner"):
        make_learner("sparc").load_state_dict(make_learner("paper").state_dict())


@pytest.mark.parametrize(
    "field, value",
    [("hidden", 0), ("members", 1.5), ("learning_rate", 0), ("beta2", 1.0), ("surprise_updates", -1)],
)
def test_bad_config_is_refused(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        SparcConfig(**{field: value})  # type: ignore[arg-type]


def test_bad_input_is_refused() -> None:
    learner = make_learner("sparc")
    with pytest.raises(ValueError, match="3 values"):
        learner.propose(np.zeros(2, dtype=np.float32))
    with pytest.raises(ValueError, match="executed_action"):
        learner.learn(np.zeros(3, dtype=np.float32), 3)


def test_a_cut_replay_keeps_the_input_statistics_and_learning_goes_on() -> None:
    learner = make_learner("sparc", seed=0)
    proposals(learner, stream(300))
    state = learner.state_dict()
    state["replay"] = {"obs": state["replay"]["obs"][:0], "actions": state["replay"]["actions"][:0]}
    restored = make_learner("sparc")
    restored.load_state_dict(state)
    assert restored.state_dict()["inputs"] == learner.state_dict()["inputs"]
    made = proposals(restored, stream(200, seed=4))
    assert sum(p.action != a for p, (_o, a) in zip(made[-100:], stream(200, seed=4)[-100:], strict=True)) <= 8


def test_recent_decisions_outvote_old_ones_when_the_supervisor_changes_its_mind() -> None:
    learner = make_learner("sparc", seed=0)
    pairs = stream(800, seed=5)
    proposals(learner, pairs[:400])
    flipped = [(obs, {0: 1, 1: 0, 2: 2}[a]) for obs, a in pairs[400:]]  # waving and encouragement swap
    made = proposals(learner, flipped)
    late = sum(p.action != a for p, (_o, a) in zip(made[-100:], flipped[-100:], strict=True))
    assert late <= 10


def test_through_the_engine_it_needs_few_corrections_on_a_child_it_was_not_tuned_for() -> None:
    from app.engine import run
    from app.sim.child import ChildDynamics, ChildEnv, ChildProfile
    from app.supervisor import ScriptedSupervisor

    env = ChildEnv(ChildProfile(0.7, 0.45), dynamics=ChildDynamics(decay_mean=0.07, boost_mean=0.15))
    records = run(env, make_learner("sparc", seed=3), ScriptedSupervisor(0.7, 0.45), 800, 3)
    interventions = [r.intervened for r in records]
    assert sum(interventions) <= 80  # random proposals: about 530
    assert sum(interventions[-200:]) <= 8
