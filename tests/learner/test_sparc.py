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
    views = net.views(flat)
    h = torch.relu(torch.baddbmm(views["b1"], x, views["w1"]))
    logits = torch.baddbmm(views["b2"], h, views["w2"])
    loss = -(torch.log_softmax(logits, dim=2) * onehot).sum()
    loss.backward()
    assert flat.grad is not None
    torch.testing.assert_close(net.grad, flat.grad, rtol=1e-5, atol=1e-6)


def test_the_ensembles_adam_step_is_torchs_adam() -> None:
    net = Ensemble(members=2, hidden=5)
    net.initialise(1.0, torch.Generator().manual_seed(0))
    flat = net.flat.clone().requires_grad_(True)
    optimiser = torch.optim.Adam([flat], lr=0.01, betas=(0.9, 0.999), eps=1e-8, foreach=False)
    g = torch.Generator().manual_seed(1)
    for _ in range(30):
        x = torch.rand((2, 8, 3), generator=g)
        onehot = torch.eye(3)[torch.randint(0, 3, (2, 8), generator=g)]
        with torch.no_grad():
            net.backward(x, onehot)
            net.adam_step(0.01, 0.9, 0.999, 1e-8)
        optimiser.zero_grad()
        views = net.views(flat)
        h = torch.relu(torch.baddbmm(views["b1"], x, views["w1"]))
        loss = -(torch.log_softmax(torch.baddbmm(views["b2"], h, views["w2"]), dim=2) * onehot).sum()
        loss.backward()
        optimiser.step()
        torch.testing.assert_close(net.flat, flat.detach(), rtol=1e-5, atol=1e-6)
    assert net.steps == 30
    torch.testing.assert_close(net.m, optimiser.state[flat]["exp_avg"], rtol=1e-5, atol=1e-7)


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


# -- starting from earlier children (as_prior) --------------------------------------------------

# Computed (on AMD) with the commit before as_prior existed: a learner that is never marked as
# prior must propose and learn as it did (the figures of docs/learners.md rest on it). Float32
# kernels differ between CPUs, so these are compared within a tolerance and a band: measured,
# AVX2 and AVX-512 (Intel) and AMD differ by about 2e-11 here and give 33 interventions; torch's
# scalar kernels (ATEN_CPU_CAPABILITY=default) differ by 2.6e-3 and give 35 (docs/learners.md,
# "Floats and CPUs"). A change to the algorithm moves them by more.
FROM_SCRATCH_SCORES_AT_400 = (-0.99998, 0.96956, -0.96958)  # to 5 places: compared within 1e-2
FROM_SCRATCH_ENGINE_INTERVENTIONS = range(29, 38)


def test_a_from_scratch_learner_is_unchanged_by_as_prior_existing() -> None:
    from app.engine import run
    from app.sim import ChildEnv, get_profile
    from app.supervisor import ScriptedSupervisor

    made = proposals(make_learner("sparc", seed=7), stream(400, seed=11))
    assert made[-1].scores == pytest.approx(FROM_SCRATCH_SCORES_AT_400, abs=1e-2)
    p = get_profile("low")
    sup = ScriptedSupervisor(p.motivation_threshold, p.engagement_threshold)
    # The networks alone (the tree and the linear path propose over the first 300: test_tree.py).
    networks = make_learner("sparc", seed=3, linear_decisions=0, tree_decisions=0)
    records = run(ChildEnv(p), networks, sup, 300, 3)
    assert sum(r.intervened for r in records) in FROM_SCRATCH_ENGINE_INTERVENTIONS


def _pretrained(seed: int = 0) -> SparcLearner:
    learner = make_learner("sparc", seed=seed)
    proposals(learner, stream(400, seed=5))  # thresholds 0.5
    return learner  # type: ignore[return-value]


def test_as_prior_keeps_the_proposals_lowers_the_confidence_and_marks_the_replay() -> None:
    learner = _pretrained()
    probe = [obs for obs, _ in stream(100, seed=8)]
    before = [learner.propose(x) for x in probe]
    inputs = learner.state_dict()["inputs"]
    rng = learner.state_dict()["generator"]
    learner.as_prior()
    after = [learner.propose(x) for x in probe]
    # Scaling every member's logits keeps each member's winner; the winner of their mean
    # probabilities may flip only where it was a near-tie (a margin of 0.003 flipped with torch's
    # scalar kernels, ATEN_CPU_CAPABILITY=default; none flips with AVX2 or AVX-512).
    moved = [i for i, (a, b) in enumerate(zip(after, before, strict=True)) if a.action != b.action]
    assert all(before[i].confidence < 0.01 for i in moved) and len(moved) <= 2
    assert np.mean([p.confidence for p in after]) < np.mean([p.confidence for p in before])
    assert learner.prior_decisions == 400 and learner.state_dict()["prior"]["strength"] == 20.0
    now = learner.state_dict()["inputs"]
    assert now["count"] == 10 and now["mean"] == inputs["mean"]
    np.testing.assert_allclose(np.array(now["m2"]) / 10, np.array(inputs["m2"]) / 400, rtol=1e-12)
    assert torch.equal(learner.state_dict()["generator"], rng)  # no randomness used


def test_minibatches_after_as_prior_draw_prior_decisions_less_and_less() -> None:
    learner = _pretrained()
    assert learner.config.prior_strength == 20.0
    learner.as_prior()
    prior = torch.from_numpy(learner.replay.states(0, 400).copy())

    def prior_share(*, only_new: bool = False) -> float:
        raw = learner.replay.minibatch(torch.Generator().manual_seed(0), only_new=only_new)[..., :3]
        drawn = (raw.reshape(-1, 1, 3) == prior).all(dim=2).any(dim=1)
        return float(drawn.float().mean())

    shares = []
    for new, (obs, action) in enumerate(stream(300, seed=9), start=1):
        learner.propose(obs)
        learner.learn(obs, action)
        if new in (1, 20, 300):  # the new child's decisions so far (superseding may drop prior ones)
            shares.append(prior_share())
    assert shares[0] > 0.9 and 0.4 < shares[1] < 0.6 and shares[2] < 0.12
    assert prior_share(only_new=True) == 0.0  # what the updates after a surprise draw


def test_after_as_prior_it_learns_a_moved_boundary_and_round_trips_bit_for_bit() -> None:
    from tests.learner.conftest import rule

    learner = _pretrained()
    learner.as_prior()
    rng = np.random.default_rng(3)
    states = rng.random((400, 3), dtype=np.float32)
    moved = [(s, rule(s, motivation=0.8, engagement=0.3)) for s in states]
    proposals(learner, moved[:150])
    restored = SparcLearner(seed=99)
    restored.load_state_dict(round_trip(learner))
    assert learner.superseded > 0  # where the moved boundary contradicts them, prior decisions left
    assert restored.prior_decisions == learner.prior_decisions == 400 - learner.superseded
    later = proposals(learner, moved[150:])
    assert proposals(restored, moved[150:]) == later
    assert sum(p.action != a for p, (_o, a) in zip(later[-100:], moved[-100:], strict=True)) <= 8


def test_a_state_saved_before_as_prior_existed_loads_as_not_prior() -> None:
    state = _pretrained().state_dict()
    del state["prior"]
    learner = SparcLearner()
    learner.load_state_dict(state)
    assert learner.prior_decisions == 0


@pytest.mark.parametrize(
    "field, value", [("prior_strength", -1.0), ("prior_inputs", 0), ("shrink", 0.0), ("shrink", 1.5)]
)
def test_bad_prior_settings_are_refused(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        SparcConfig(**{field: value})  # type: ignore[arg-type]
