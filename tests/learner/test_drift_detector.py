"""The drift detector (app/learner/drift.py), through its own API: ``update`` then ``drift_detected``."""

from __future__ import annotations

import numpy as np
import pytest

from app.learner.drift import DriftDetector


def feed(detector: DriftDetector, rate: float, n: int, seed: int = 0) -> list[bool]:
    """``n`` decisions, each overridden with probability ``rate``; ``drift_detected`` after each."""
    rng = np.random.default_rng(seed)
    seen = []
    for overridden in rng.random(n) < rate:
        detector.update(bool(overridden))
        seen.append(detector.drift_detected)
    return seen


def test_a_settled_child_is_not_taken_to_drift() -> None:
    detector = DriftDetector(on=0.035, off=0.0, window=250, warmup=400)
    feed(detector, 0.1, 100)  # being learnt: overridden often, early in the warm-up
    assert not any(feed(detector, 0.01, 2000, seed=1))


def test_a_rate_that_stays_up_after_the_warmup_is_a_drift() -> None:
    detector = DriftDetector(on=0.035, off=0.0, window=250, warmup=400)
    seen = feed(detector, 0.06, 1000)
    assert not any(seen[:400])  # never within the warm-up, however high the rate
    assert seen[-1] and detector.rate > 0.035


def test_with_off_zero_it_holds_and_with_a_gap_it_lets_go() -> None:
    held = DriftDetector(on=0.03, off=0.0, window=100, warmup=0)
    feed(held, 0.2, 200)
    assert not any(not d for d in feed(held, 0.0, 1000))  # the rate falls to 0: still a drift
    freed = DriftDetector(on=0.03, off=0.015, window=100, warmup=0)
    feed(freed, 0.2, 200)
    seen = feed(freed, 0.0, 1000)
    assert seen[0] and not seen[-1]


def test_restart_watches_afresh_and_on_one_is_never() -> None:
    detector = DriftDetector(on=0.03, window=100, warmup=50)
    feed(detector, 0.2, 200)
    assert detector.drift_detected
    detector.restart()
    assert (detector.drift_detected, detector.seen, detector.rate) == (False, 0, 0.0)
    never = DriftDetector(on=1.0, warmup=0)
    assert not any(feed(never, 0.9, 500))


def test_state_round_trips_and_a_missing_state_is_a_fresh_one() -> None:
    detector = DriftDetector(on=0.03, window=100, warmup=50)
    feed(detector, 0.2, 200)
    again = DriftDetector(on=0.03, window=100, warmup=50)
    again.load_state_dict(detector.state_dict())
    assert again.state_dict() == detector.state_dict()
    assert feed(again, 0.01, 300, seed=2) == feed(detector, 0.01, 300, seed=2)
    again.load_state_dict(None)
    assert again.state_dict() == DriftDetector().state_dict()


@pytest.mark.parametrize(
    "settings", [{"on": 0.01, "off": 0.02}, {"on": 1.5}, {"off": -0.1}, {"window": 0}, {"warmup": -1}]
)
def test_bad_settings_are_refused(settings: dict) -> None:
    with pytest.raises(ValueError):
        DriftDetector(**settings)
