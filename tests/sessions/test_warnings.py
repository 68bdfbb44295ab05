"""Warnings: earlier setbacks of the same action in a similar state, nearest first."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from app.domain import Action, DecisionKind, WarningReason
from app.engine import StepRecord
from app.learner import make_learner
from app.sessions.warnings import UNIFORM_SD, WarningIndex, setbacks_of


def step(
    n: int, state: tuple[float, float, float], proposed: Action, decision: DecisionKind, **kw: object
) -> StepRecord:
    executed = kw.pop("executed", proposed)
    values: dict[str, object] = {
        "step": n,
        "state": state,
        "proposed_action": proposed,
        "scores": (0.0, 0.0, 0.0),
        "confidence": 0.5,
        "decision": decision,
        "supervisor_action": executed,
        "executed_action": executed,
        "intervened": executed != proposed,
        "state_after": state,
        "reward": 0.0,
    }
    values.update(kw)
    return StepRecord(**values)  # type: ignore[arg-type]


P, W, E = Action.PROPOSITION, Action.WAVING, Action.ENCOURAGEMENT


def test_overrides_and_falls_in_performance_are_setbacks() -> None:
    overridden = step(1, (0.5, 0.5, 0.5), P, DecisionKind.OVERRIDDEN, executed=E)
    assert setbacks_of(overridden) == [(P, WarningReason.OVERRIDDEN)]
    fell = step(2, (0.5, 0.5, 0.5), P, DecisionKind.TIMED_OUT, reward=-0.01)
    assert setbacks_of(fell) == [(P, WarningReason.PERFORMANCE_FELL)]
    both = step(3, (0.5, 0.5, 0.5), E, DecisionKind.OVERRIDDEN, executed=P, reward=-0.01)
    assert setbacks_of(both) == [(E, WarningReason.OVERRIDDEN), (P, WarningReason.PERFORMANCE_FELL)]
    assert setbacks_of(step(4, (0.5, 0.5, 0.5), P, DecisionKind.ACCEPTED, reward=0.02)) == []
    # A slip the supervisor took back warns of nothing; what happened to the child still does.
    assert setbacks_of(replace(both, excluded=True)) == [(P, WarningReason.PERFORMANCE_FELL)]


def test_a_proposal_is_warned_of_the_same_action_nearby_only() -> None:
    index = WarningIndex(radius=0.25)
    index.observe("s", step(31, (0.4, 0.50, 0.55), P, DecisionKind.OVERRIDDEN, executed=E))
    near = index.warnings((0.4, 0.52, 0.56), P)
    assert [(w.step, w.session_id, w.reason) for w in near] == [(31, "s", WarningReason.OVERRIDDEN)]
    assert near[0].distance == pytest.approx(np.hypot(0.02, 0.01) / UNIFORM_SD)
    assert index.warnings((0.4, 0.52, 0.56), W) == ()  # another action
    assert index.warnings((0.4, 0.9, 0.9), P) == ()  # far away


def test_nearest_first_at_most_limit_and_recent_first_at_equal_distance() -> None:
    index = WarningIndex(radius=1.0, limit=2)
    index.observe("s", step(1, (0.5, 0.5, 0.60), P, DecisionKind.OVERRIDDEN, executed=E))
    index.observe("s", step(2, (0.5, 0.5, 0.52), P, DecisionKind.OVERRIDDEN, executed=E))
    index.observe("s", step(3, (0.5, 0.5, 0.48), P, DecisionKind.TIMED_OUT, reward=-0.01))
    warned = index.warnings((0.5, 0.5, 0.5), P)
    assert [w.step for w in warned] == [3, 2]
    assert len(index) == 3


def test_an_excluded_override_stops_warning() -> None:
    index = WarningIndex()
    index.observe("s", step(5, (0.5, 0.5, 0.5), P, DecisionKind.OVERRIDDEN, executed=E, reward=0.0))
    index.observe_all([("other", step(5, (0.5, 0.5, 0.5), P, DecisionKind.OVERRIDDEN, executed=E))])
    index.forget_override("s", 5)
    assert [(w.session_id, w.step) for w in index.warnings((0.5, 0.5, 0.5), P)] == [("other", 5)]


def test_the_learners_standardisation_is_the_space() -> None:
    learner = make_learner("sparc", seed=0)
    rng = np.random.default_rng(0)
    for s in rng.random((50, 3), dtype=np.float32):
        learner.propose(s)
        learner.learn(s, 0)
    index = WarningIndex(radius=10.0, use=(0, 1, 2))
    index.observe("s", step(1, (0.3, 0.4, 0.5), P, DecisionKind.OVERRIDDEN, executed=E))
    (w,) = index.warnings((0.35, 0.45, 0.55), P, learner)
    a, b = learner.standardise(np.array([[0.3, 0.4, 0.5], [0.35, 0.45, 0.55]]))
    assert w.distance == pytest.approx(float(np.linalg.norm(a - b)))
    only_em = WarningIndex(radius=10.0)  # the default: performance left out
    only_em.observe("s", step(1, (0.0, 0.4, 0.5), P, DecisionKind.OVERRIDDEN, executed=E))
    assert only_em.warnings((1.0, 0.4, 0.5), P)[0].distance == 0.0


@pytest.mark.parametrize("use", [(1, 2), (0, 2)])
@pytest.mark.parametrize("standardising", [False, True])
def test_many_setbacks_are_searched_as_every_state_standardised_would_be(
    use: tuple[int, ...], standardising: bool
) -> None:
    """Past the buffer's first sizes, after forgetting and with or without the learner's scale: the
    warnings of the affine shortcut are those of standardising every setback's state."""
    rng = np.random.default_rng(3)
    learner = make_learner("sparc", seed=0) if standardising else None
    if learner is not None:
        for s in rng.random((40, 3), dtype=np.float32) * 0.4:  # inputs of unequal spread
            learner.propose(s)
            learner.learn(s, 0)
    index, kept = WarningIndex(radius=0.6, limit=5, use=use), []
    for n, state in enumerate(map(tuple, rng.random((150, 3)).tolist())):
        index.observe("s", step(n, state, P, DecisionKind.OVERRIDDEN, executed=E))
        kept.append((n, state))
        if n % 40 == 39:
            index.forget_override("s", n - 7)
            kept = [(m, st) for m, st in kept if m != n - 7]
    for here in map(tuple, rng.random((20, 3)).tolist()):
        rows = np.array([here] + [st for _, st in kept])
        points = (learner.standardise(rows) if learner is not None else rows / UNIFORM_SD)[:, list(use)]
        distance = np.linalg.norm(points[1:] - points[0], axis=1)
        near = sorted((d, -i) for i, d in enumerate(distance) if d <= 0.6)[:5]
        warned = index.warnings(here, P, learner)
        assert [w.step for w in warned] == [kept[-i][0] for _, i in near]
        assert [w.distance for w in warned] == pytest.approx([d for d, _ in near], abs=1e-12)
    assert len(index) == len(kept) == 147


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="radius and limit must be positive"):
        WarningIndex(radius=0)
    for use in [(), (1, 3)]:
        with pytest.raises(ValueError, match="use names the inputs compared"):
            WarningIndex(use=use)
