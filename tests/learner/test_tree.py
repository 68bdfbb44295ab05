"""The sparc learner's young tree (app/learner/tree.py): a classification tree while new to a child."""

from __future__ import annotations

import numpy as np
import pytest

from app.learner import make_learner
from app.learner.tree import grow, tree_proposal
from tests.learner.conftest import first_interventions, proposals, round_trip, rule, stream, train


def test_the_tree_draws_the_rule_s_regions_corners_included(labelled_set) -> None:
    states, labels = labelled_set
    tree = grow(states, labels)
    probe = np.random.default_rng(3).random((500, 3))
    predicted = np.array([tree_proposal(tree, s)[1] for s in probe])
    # The grid's neighbours straddle 0.5 at 0.436 and 0.564: the midpoint is the rule's threshold.
    assert np.array_equal(predicted, [rule(s) for s in probe])


def test_its_confidence_falls_across_a_gap_to_zero_at_the_midpoint(labelled_set) -> None:
    tree = grow(*labelled_set)
    width = np.linspace(0.05, 0.95, 8)[4] - np.linspace(0.05, 0.95, 8)[3]
    probs, action, confidence = tree_proposal(tree, np.array([0.2, 0.9, 0.9]))
    assert (action, confidence, probs) == (2, 1.0, [0.0, 0.0, 1.0])  # outside every gap: sure
    probs, action, confidence = tree_proposal(tree, np.array([0.2, 0.9, 0.47]))
    assert action == 0 and confidence == pytest.approx(2 * 0.03 / width)
    # The rival across that split (motivation above 0.5, engagement 0.9: a proposition).
    assert probs == pytest.approx([(1 + confidence) / 2, 0.0, (1 - confidence) / 2])
    assert tree_proposal(tree, np.array([0.2, 0.9, 0.5]))[2] == pytest.approx(0.0, abs=1e-6)


def test_few_or_contradictory_decisions_make_a_leaf() -> None:
    one = grow(np.array([[0.1, 0.2, 0.3]]), np.array([1]))
    assert tree_proposal(one, np.array([0.9, 0.9, 0.9])) == ([0.0, 1.0, 0.0], 1, 1.0)
    same = np.array([[0.5, 0.5, 0.5]] * 3)
    assert tree_proposal(grow(same, np.array([2, 1, 1])), same[0])[1] == 1  # the most frequent
    assert tree_proposal(grow(same[:2], np.array([2, 1])), same[0])[1] == 1  # a tie: the lowest
    with pytest.raises(ValueError, match="at least one decision"):
        grow(np.zeros((0, 3)), np.zeros(0, dtype=np.int64))


def test_the_same_decisions_grow_the_same_tree() -> None:
    pairs = stream(150, seed=4)
    states, actions = np.array([s for s, _ in pairs]), np.array([a for _, a in pairs])
    a, b = grow(states, actions), grow(states.copy(), actions.copy())
    assert a.feature == b.feature and a.threshold == b.threshold and a.low == b.low


def test_it_cuts_the_interventions_of_the_first_steps_through_the_engine() -> None:
    assert first_interventions({"tree_decisions": 300}) < first_interventions({"tree_decisions": 0})


@pytest.mark.parametrize("cut", [1, 25, 150])
def test_a_round_trip_while_it_proposes_continues_bit_for_bit(cut: int) -> None:
    pairs = stream(260, seed=6)
    original = make_learner("sparc", seed=2, batch_size=32, tree_decisions=200)
    proposals(original, pairs[:cut])
    restored = make_learner("sparc", seed=0)
    proposals(restored, [(s, 1) for s, _ in stream(cut, seed=99)])  # as many others, their tree grown:
    restored.propose(pairs[cut][0])  # load_state_dict drops it
    restored.load_state_dict(round_trip(original))
    assert restored.state_dict()["tree"] == original.state_dict()["tree"]
    assert proposals(restored, pairs[cut:]) == proposals(original, pairs[cut:])


def test_it_is_regrown_after_a_decision_it_got_wrong_or_left_open_and_every_tenth() -> None:
    learner = make_learner("sparc", seed=2)
    grown = []
    for obs, action in stream(120, seed=6):
        learner.propose(obs)
        learner.learn(obs, action)
        learner.propose(obs)  # the tree of the decisions so far
        grown.append(learner.state_dict()["tree"]["grown"])
    assert all(g <= n for n, g in enumerate(grown, start=1))  # on the decisions so far
    assert len(set(grown)) < len(grown) // 2  # kept, mostly
    state = learner.state_dict()
    del state["tree"]  # saved before the tree: regrown on the next proposal
    restored = make_learner("sparc", seed=0)
    restored.load_state_dict(state)
    assert restored.propose(stream(1, seed=3)[0][0]).action in (0, 1, 2)


def test_the_networks_and_the_linear_path_take_over_after_it() -> None:
    pairs = stream(80, seed=9)
    learner = make_learner("sparc", seed=1, tree_decisions=20, linear_decisions=60)
    made = proposals(learner, pairs[:21])
    # The linear path is fitted beside the tree (it is scored against it), and proposes after it.
    assert np.abs(np.array(learner.state_dict()["linear"]["theta"])).max() > 0
    without = make_learner("sparc", seed=1, tree_decisions=0, linear_decisions=60)
    assert proposals(without, pairs[:21])[0] == made[0]  # no decision yet: the networks propose
    assert proposals(learner, pairs[21:]) == proposals(without, pairs[21:])
    networks = make_learner("sparc", seed=1, tree_decisions=0, linear_decisions=0)
    assert made[1:] != proposals(networks, pairs[:21])[1:]


def diagonal(obs: np.ndarray) -> int:
    """A rule that is not thresholds on the inputs: motivation and engagement mixed."""
    _performance, engagement, motivation = (float(v) for v in obs)
    return rule(np.array([0.0, 0.65 * engagement + 0.35 * motivation, 0.65 * motivation + 0.35 * engagement]))


def test_on_a_rule_of_thresholds_the_tree_keeps_proposing() -> None:
    learner = make_learner("sparc", seed=3)
    made = proposals(learner, stream(150, seed=12))
    first, tree_mistakes, other_mistakes = learner.state_dict()["tree"]["young"][:3]
    assert first == 0 and tree_mistakes < other_mistakes
    obs = stream(1, seed=40)[0][0]
    assert learner.propose(obs).scores == make_learner_tree_scores(learner, obs)
    without = proposals(make_learner("sparc", seed=3, tree_decisions=0), stream(150, seed=12))
    wrong = [
        sum(p.action != a for p, (_, a) in zip(m, stream(150, seed=12), strict=True)) for m in (made, without)
    ]
    assert wrong[0] < wrong[1]


def make_learner_tree_scores(learner, obs: np.ndarray) -> tuple[float, ...]:
    """The scores the young tree itself gives ``obs`` (what the learner proposes while it leads)."""
    probs, _, _ = tree_proposal(learner.tree.current(learner.phase().tree), obs)
    return tuple(2.0 * q - 1.0 for q in probs)


def test_on_a_diagonal_rule_the_linear_path_takes_over_from_the_tree() -> None:
    rng = np.random.default_rng(8)
    pairs = [(s, diagonal(s)) for s in rng.random((200, 3), dtype=np.float32)]
    learner = make_learner("sparc", seed=3)
    proposals(learner, pairs[:150])
    _, tree_mistakes, other_mistakes = learner.state_dict()["tree"]["young"][:3]
    assert tree_mistakes > other_mistakes + 1
    # Not leading, the tree leaves the proposals to the rest: those of a learner without it.
    without = make_learner("sparc", seed=3, tree_decisions=0)
    proposals(without, pairs[:150])
    assert proposals(learner, pairs[150:160]) == proposals(without, pairs[150:160])
    restored = make_learner("sparc", seed=0)
    restored.load_state_dict(round_trip(learner))
    assert restored.state_dict()["tree"]["young"] == learner.state_dict()["tree"]["young"]
    assert proposals(restored, pairs[160:]) == proposals(learner, pairs[160:])


def test_after_as_prior_it_grows_on_the_new_child_alone(labelled_set) -> None:
    learner = make_learner("sparc", seed=1)
    train(learner, *labelled_set, passes=1)
    learner.as_prior()
    obs = np.array([0.5, 0.9, 0.9], dtype=np.float32)
    learner.learn(obs, 0)  # one decision of the new child: the tree is its one leaf
    assert learner.propose(np.array([0.5, 0.9, 0.1], dtype=np.float32)).action == 0


def test_a_forgotten_decision_leaves_the_tree() -> None:
    learner = make_learner("sparc", seed=1)
    a, b = np.array([0.5, 0.2, 0.2], dtype=np.float32), np.array([0.5, 0.8, 0.8], dtype=np.float32)
    learner.learn(a, 0)
    learner.learn(b, 2)
    assert learner.propose(b).action == 2
    assert learner.forget(b, 2, relearn=0)
    assert learner.propose(b).action == 0  # one decision left: its leaf


def test_a_bad_tree_setting_is_refused() -> None:
    with pytest.raises(ValueError, match="tree_decisions"):
        make_learner("sparc", tree_decisions=-1)
