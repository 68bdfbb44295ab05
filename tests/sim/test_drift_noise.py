"""A child whose thresholds drift, and a child seen through noise (``ChildEnv``'s public API)."""

from __future__ import annotations

import numpy as np
import pytest

from app.domain import Action
from app.sim import ChildEnv, ChildProfile, ProfileChange, ThresholdDrift, get_profile


def test_thresholds_drift_linearly_then_stay() -> None:
    env = ChildEnv(ChildProfile(0.6, 0.5), drift=ThresholdDrift(0.2, 100))
    env.reset(seed=0)
    seen = [(env.profile.motivation_threshold, env.profile.engagement_threshold)]
    for _ in range(150):
        env.step(Action.ENCOURAGEMENT)
        seen.append((env.profile.motivation_threshold, env.profile.engagement_threshold))
    assert seen[0] == pytest.approx((0.6, 0.5))
    assert seen[50] == pytest.approx((0.7, 0.6))
    assert seen[100] == pytest.approx((0.8, 0.7)) and seen[150] == pytest.approx((0.8, 0.7))


def test_a_drift_past_the_unit_interval_ends_at_0_95_or_0_05() -> None:
    low = get_profile("low")
    end = ThresholdDrift(0.2, 10).at(low, 10)
    assert end.motivation_threshold == pytest.approx(0.95) and end.engagement_threshold == pytest.approx(0.95)
    down = ThresholdDrift(-0.9, 10).at(ChildProfile(0.5, 0.5), 10)
    assert down.motivation_threshold == pytest.approx(0.05)


def test_after_a_change_of_profile_the_drift_carries_on_from_the_new_one() -> None:
    high, low = get_profile("high"), get_profile("low")
    env = ChildEnv(high, change=ProfileChange(5, ChildProfile(0.5, 0.5)), drift=ThresholdDrift(0.1, 10))
    env.reset(seed=0)
    for _ in range(10):
        env.step(Action.WAVING)
    assert env.profile.motivation_threshold == pytest.approx(0.6)
    assert low.motivation_threshold != env.profile.motivation_threshold


def test_the_drift_decides_whether_a_proposition_is_good() -> None:
    state = (0.5, 0.75, 0.75)
    fixed, drifting = (
        ChildEnv(ChildProfile(0.6, 0.6)),
        ChildEnv(ChildProfile(0.6, 0.6), drift=ThresholdDrift(0.3, 1)),
    )
    fixed.reset(seed=0, options={"state": state})
    drifting.reset(seed=0, options={"state": state})
    drifting.step(Action.ENCOURAGEMENT)  # one step: the thresholds are now 0.9
    drifting.set_state({**drifting.get_state(), "state": list(state)})
    assert fixed.step(Action.PROPOSITION)[4]["good_proposition"] is True
    assert drifting.step(Action.PROPOSITION)[4]["good_proposition"] is False


@pytest.mark.parametrize(("by", "steps"), [(0, 10), (1.5, 10), (True, 10), (0.1, 0), (0.1, 2.5)])
def test_bad_drifts_are_refused(by: object, steps: object) -> None:
    with pytest.raises(ValueError, match="drift"):
        ThresholdDrift(by, steps)  # type: ignore[arg-type]


def test_the_noisy_view_is_the_state_plus_noise_and_the_dynamics_are_unchanged() -> None:
    clean, noisy = ChildEnv("high"), ChildEnv("high", observation_noise=0.05)
    obs_clean, _ = clean.reset(seed=3)
    obs_noisy, _ = noisy.reset(seed=3)
    gaps = [obs_noisy - obs_clean]
    for step in range(300):
        action = step % 3
        obs_clean, *_ = clean.step(action)
        obs_noisy, *_ = noisy.step(action)
        assert np.array_equal(clean.state, noisy.state)  # the noise does not touch the child
        assert np.array_equal(obs_clean, clean.state)
        assert obs_noisy.dtype == np.float32 and np.all((obs_noisy >= 0) & (obs_noisy <= 1))
        gaps.append(obs_noisy - noisy.state)
    gaps_array = np.array(gaps)
    inside = np.abs(gaps_array) < 0.2  # away from the clipping at 0 and 1
    assert 0.04 < gaps_array[inside].std() < 0.06 and abs(gaps_array[inside].mean()) < 0.01


def test_the_noisy_view_round_trips_through_get_and_set_state() -> None:
    env = ChildEnv("asymmetric", observation_noise=0.05, drift=ThresholdDrift(0.2, 50))
    env.reset(seed=1)
    for _ in range(20):
        env.step(Action.WAVING)
    saved = env.get_state()
    later = [env.step(Action.PROPOSITION)[0] for _ in range(10)]
    again = ChildEnv("high")
    again.set_state(saved)
    assert all(
        np.array_equal(a, b)
        for a, b in zip([again.step(Action.PROPOSITION)[0] for _ in range(10)], later, strict=True)
    )
    assert again.profile == env.profile


@pytest.mark.parametrize("bad", [-0.1, 0.6, True])
def test_bad_noise_is_refused(bad: object) -> None:
    with pytest.raises(ValueError, match="observation_noise"):
        ChildEnv(observation_noise=bad)  # type: ignore[arg-type]
