"""The sparc learner keeps up with a child who changes: change detection and superseded decisions."""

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


def supervised(learner, steps: int, change: ProfileChange | None = None, child: str = "low", seed: int = 0):
    env = ChildEnv(child, change=change)
    return run(env, learner, FollowingSupervisor(env), steps, seed=seed)


def test_a_change_of_child_is_detected_once_and_the_old_decisions_become_prior_ones():
    learner = make_learner("sparc", seed=0)
    assert isinstance(learner, SparcLearner)
    supervised(learner, 700, ProfileChange(400, get_profile("high")))
    assert learner.changes == 1
    assert 395 <= learner.prior_decisions <= 420  # the decisions before the run of surprises


def test_no_change_is_detected_on_a_child_who_does_not_change():
    for child in ("high", "low"):
        learner = make_learner("sparc", seed=1)
        supervised(learner, 800, child=child, seed=1)
        assert learner.changes == 0 and learner.prior_decisions == 0  # type: ignore[attr-defined]


def test_after_a_change_it_needs_fewer_corrections_than_without_detection():
    change = ProfileChange(400, get_profile("high"))
    with_detection = supervised(make_learner("sparc", seed=2), 800, change, seed=2)
    without = supervised(make_learner("sparc", seed=2, change_surprises=0), 800, change, seed=2)
    after = [sum(r.intervened for r in records[400:]) for records in (with_detection, without)]
    assert after[0] < after[1]


def test_retraining_on_shuffled_children_never_settles_so_detects_no_change():
    learner = make_learner("sparc", seed=0)
    records = supervised(make_learner("sparc", seed=3), 300, child="low") + supervised(
        make_learner("sparc", seed=4), 300, child="high"
    )
    for i in np.random.default_rng(0).permutation(len(records)):
        learner.learn(np.asarray(records[i].state, dtype=np.float32), int(records[i].executed_action))
    assert learner.changes == 0  # type: ignore[attr-defined]


def test_after_a_change_each_minibatch_is_every_new_decision_once_while_they_are_few():
    learner = make_learner("sparc", seed=0)
    assert isinstance(learner, SparcLearner)
    supervised(learner, 450, ProfileChange(400, get_profile("high")))
    p, n, k = learner.prior_decisions, learner.decisions, learner.config.members
    assert learner.changes == 1 and 0 < n - p <= learner.config.batch_size
    rows = learner.replay.minibatch(torch.Generator())  # as a fresh learner's: no draws, no old decision
    expected = torch.from_numpy(learner.replay.rows(p, n))
    assert rows.shape == (k, n - p, 6)
    assert torch.equal(rows[1], expected)
    supervised(learner, 200, child="high", seed=1)
    assert learner.decisions - learner.prior_decisions > learner.config.batch_size
    assert learner.replay.minibatch(torch.Generator()).shape == (k, learner.config.batch_size, 6)


def test_after_as_prior_few_new_decisions_still_share_the_minibatch_with_prior_ones():
    learner = make_learner("sparc", seed=0)
    assert isinstance(learner, SparcLearner)
    supervised(learner, 200, child="low")
    learner.as_prior()
    supervised(learner, 20, child="high", seed=1)
    rows = learner.replay.minibatch(torch.Generator())
    assert rows.shape == (learner.config.members, learner.config.batch_size, 6)


@pytest.mark.parametrize(("after_change", "refitted"), [(0, False), (50, True)])
def test_after_a_change_the_linear_path_proposes_for_change_linear_decisions(after_change, refitted):
    learner = make_learner("sparc", seed=0, change_linear_decisions=after_change)
    assert isinstance(learner, SparcLearner)
    supervised(learner, 450, ProfileChange(400, get_profile("high")))
    assert learner.changes == 1
    assert (learner.state_dict()["linear"]["start"] == learner.prior_decisions) is refitted


@pytest.mark.parametrize("cut", [430, 600])
def test_a_round_trip_after_a_change_continues_bit_for_bit(cut: int):
    env = ChildEnv("low", change=ProfileChange(400, get_profile("high")))
    records = run(env, make_learner("random", seed=0), FollowingSupervisor(env), 700, seed=0)
    pairs = [(np.asarray(r.state, dtype=np.float32), int(r.supervisor_action)) for r in records]
    original = make_learner("sparc", seed=5)
    proposals(original, pairs[:400])
    flipped = [(obs, {0: 1, 1: 0, 2: 2}[a]) for obs, a in pairs[400:]]  # a new rule: a change
    proposals(original, flipped[: cut - 400])
    restored = make_learner("sparc", seed=9)
    restored.load_state_dict(round_trip(original))
    assert proposals(restored, flipped[cut - 400 :]) == proposals(original, flipped[cut - 400 :])
    saved, again = original.state_dict(), restored.state_dict()
    assert torch.equal(saved["params"], again["params"]) and saved["change"] == again["change"]


@pytest.mark.parametrize("config", [{}, {"supersede_radius": 0.5}], ids=["default", "0.5"])
def test_supersede_drops_only_nearby_prior_decisions_of_another_action(config: dict[str, float]):
    learner = make_learner("sparc", seed=0, **config)
    assert isinstance(learner, SparcLearner)
    rng = np.random.default_rng(0)
    near = np.array([0.5, 0.5, 0.5], dtype=np.float32)
    for _ in range(40):
        learner.learn(near + rng.normal(0, 0.01, 3).astype(np.float32), 0)
        learner.learn(rng.uniform(0, 1, 3).astype(np.float32), 2)
    learner.as_prior()
    before = learner.prior_decisions
    learner.propose(near)
    learner.learn(near, 1)  # surprising: everything near said encouragement
    assert learner.superseded >= 30 and learner.prior_decisions == before - learner.superseded
    kept = learner.state_dict()["replay"]["actions"]
    assert int((kept == 2).sum()) >= 35  # the far decisions of another action stay


def test_no_superseding_when_switched_off():
    learner = make_learner("sparc", seed=0, supersede_radius=0.0)
    near = np.array([0.5, 0.5, 0.5], dtype=np.float32)
    for _ in range(40):
        learner.learn(near, 0)
    learner.as_prior()
    learner.propose(near)
    learner.learn(near, 1)
    assert learner.superseded == 0 and learner.prior_decisions == 40


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("change_window", 0),
        ("change_settled", 1.5),
        ("shrink", 0.0),
        ("supersede_radius", -1.0),
        ("change_linear_decisions", -1),
    ],
)
def test_bad_change_knobs_are_refused(field: str, value: object):
    with pytest.raises(ValueError, match=field):
        make_learner("sparc", **{field: value})


def test_as_prior_starts_the_count_of_changes_again_for_the_new_child():
    from app.learner.sparc import PhaseKind

    learner = make_learner("sparc", seed=0)
    assert isinstance(learner, SparcLearner)
    supervised(learner, 700, ProfileChange(400, get_profile("high")))
    phase = learner.phase()
    assert learner.changes == 1 and phase.kind is PhaseKind.AFTER_CHANGE
    assert phase.tree.length == learner.config.change_tree_decisions
    learner.as_prior()
    c = learner.config
    assert learner.changes == 0
    # The new child is not treated as after a change: no boost, the usual windows.
    phase = learner.phase()
    assert phase.kind is PhaseKind.NEW and not phase.boost
    assert phase.tree.length == c.tree_decisions and phase.linear_decisions == c.linear_decisions
    assert learner.state_dict()["change"]["count"] == 0
