"""The young tree after a detected change: for ``change_tree_decisions``, and the kept tree (the new
decisions and the old ones they do not contradict) beside the tree of the new ones alone."""

from __future__ import annotations

import numpy as np
import pytest

from app.engine import run
from app.learner import make_learner
from app.learner.sparc import SparcLearner
from app.sim import ChildEnv, ProfileChange, get_profile
from app.supervisor import FollowingSupervisor
from tests.learner.conftest import proposals, round_trip

FLIP = {0: 1, 1: 0, 2: 2}


def changed_stream(steps: int = 900, at: int = 400) -> list[tuple[np.ndarray, int]]:
    """A child's states labelled by the rule, the labels of two actions swapped from ``at`` on."""
    env = ChildEnv("low", change=ProfileChange(at, get_profile("high")))
    records = run(env, make_learner("random", seed=0), FollowingSupervisor(env), steps, seed=0)
    pairs = [(np.asarray(r.state, dtype=np.float32), int(r.supervisor_action)) for r in records]
    return pairs[:at] + [(obs, FLIP[a]) for obs, a in pairs[at:]]


@pytest.mark.parametrize(("window", "young"), [(300, False), (500, True), (0, False)])
def test_after_a_change_the_tree_proposes_for_change_tree_decisions(window: int, young: bool) -> None:
    config = {"change_tree_decisions": window} if window else {"tree_decisions": 0}
    learner = make_learner("sparc", seed=5, **config)
    assert isinstance(learner, SparcLearner)
    proposals(learner, changed_stream(820))
    assert learner.changes == 1
    assert 350 < learner.decisions - learner.prior_decisions < 450
    assert (learner.tree.current(learner.phase().tree) is not None) is young


def test_the_kept_tree_grows_on_the_old_decisions_no_new_one_contradicts() -> None:
    learner = make_learner("sparc", seed=5, change_tree_keep=300, change_tree_radius=0.1)
    assert isinstance(learner, SparcLearner)
    proposals(learner, changed_stream(460))
    assert learner.changes == 1 and learner.phase().tree.keeps_old
    first, n = learner.prior_decisions, learner.decisions
    rows = learner.state_dict()["replay"]
    states, actions = rows["obs"].numpy(), rows["actions"].numpy()
    kept = 0
    for i in range(first - 300, first):
        contradicted = any(
            actions[j] != actions[i] and np.abs(states[j] - states[i]).max() < 0.1 for j in range(first, n)
        )
        kept += not contradicted
    assert 0 < kept < 300  # some old decisions are contradicted, most of them not
    tree = learner.tree.grow(first, n, keep=True)
    assert tree.counts[0].sum() == kept + n - first
    assert learner.tree.grow(first, n).counts[0].sum() == n - first


def test_the_kept_tree_and_the_new_one_are_scored_after_the_change_only() -> None:
    learner = make_learner("sparc", seed=5, change_tree_keep=300)
    assert isinstance(learner, SparcLearner)
    pairs = changed_stream(600)
    proposals(learner, pairs[:390])
    saved = learner.state_dict()["tree"]
    assert not learner.phase().tree.keeps_old  # no kept tree before the change
    assert "kept" not in saved and saved["young"][3:] == [0, 0]
    proposals(learner, pairs[390:])
    first, _, _, kept_mistakes, new_mistakes = learner.state_dict()["tree"]["young"]
    assert first == learner.prior_decisions and kept_mistakes + new_mistakes > 0
    assert learner.tree.kept_leads() is (kept_mistakes < new_mistakes)


def test_the_contradicted_decisions_checked_as_they_come_are_those_of_a_fresh_check() -> None:
    learner = make_learner("sparc", seed=5)
    assert isinstance(learner, SparcLearner)
    pairs = changed_stream(560)
    proposals(learner, pairs[:520])
    assert learner.forget(*pairs[515])  # a decision since the change leaves: checked afresh
    proposals(learner, pairs[520:])
    first, n = learner.prior_decisions, learner.decisions
    moved = learner.clock - n
    learner.tree.current(learner.phase().tree)
    cached = learner.tree.grow(first, n, keep=True, moved=moved)
    learner.tree.forget_checks()
    fresh = learner.tree.grow(first, n, keep=True, moved=moved)
    assert cached.feature == fresh.feature and cached.threshold == fresh.threshold
    assert [c.tolist() for c in cached.counts] == [c.tolist() for c in fresh.counts]


def test_after_as_prior_no_kept_tree_even_if_retraining_counted_changes() -> None:
    learner = make_learner("sparc", seed=5)
    assert isinstance(learner, SparcLearner)
    proposals(learner, changed_stream(460))
    assert learner.changes == 1
    learner.as_prior()
    proposals(learner, changed_stream(40))
    assert not learner.phase().tree.keeps_old and "kept" not in learner.state_dict()["tree"]


def test_without_change_tree_keep_only_the_new_decisions_tree_is_grown() -> None:
    learner = make_learner("sparc", seed=5, change_tree_keep=0)
    proposals(learner, changed_stream(460))
    assert learner.changes == 1 and not learner.phase().tree.keeps_old
    saved = learner.state_dict()["tree"]
    assert "kept" not in saved and saved["young"][3:] == [0, 0]


@pytest.mark.parametrize("cut", [430, 600, 880])
def test_a_round_trip_with_the_kept_tree_continues_bit_for_bit(cut: int) -> None:
    pairs = changed_stream(960)
    original = make_learner("sparc", seed=5, change_tree_keep=300)
    proposals(original, pairs[:cut])
    assert original.changes == 1 and "kept" in original.state_dict()["tree"]  # both trees in play
    restored = make_learner("sparc", seed=9)
    restored.load_state_dict(round_trip(original))
    assert restored.state_dict()["tree"] == original.state_dict()["tree"]
    assert proposals(restored, pairs[cut:]) == proposals(original, pairs[cut:])
    assert restored.state_dict()["tree"] == original.state_dict()["tree"]


@pytest.mark.parametrize(
    ("field", "value"),
    [("change_tree_decisions", -1), ("change_tree_keep", -1), ("change_tree_radius", -0.1)],
)
def test_bad_kept_tree_knobs_are_refused(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        make_learner("sparc", **{field: value})
