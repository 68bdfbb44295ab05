"""The child model: each rule in expectation, clipping, seeding, save and restore, check_env."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from app.domain import Action
from app.sim import PROFILES, ChildDynamics, ChildEnv, ChildProfile, get_profile

D = ChildDynamics()
N = 4000  # draws per expectation; standard errors are ~0.001 or less


def mean_change(action: Action, state, profile="high", n=N) -> np.ndarray:
    """Mean of (state after - state before) for one action from a fixed state, over many seeds."""
    env = ChildEnv(profile)
    deltas = np.empty((n, 3))
    for seed in range(n):
        obs, _ = env.reset(seed=seed, options={"state": state})
        after, *_ = env.step(int(action))
        deltas[seed] = after.astype(np.float64) - obs.astype(np.float64)
    return deltas.mean(axis=0)


def test_passes_gymnasium_check_env():
    env = ChildEnv("high")
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (3,)
    assert env.observation_space.dtype == np.float32
    assert env.action_space.n == 3


def test_profiles_are_the_papers():
    assert (PROFILES["high"].motivation_threshold, PROFILES["high"].engagement_threshold) == (0.6, 0.6)
    assert (PROFILES["asymmetric"].motivation_threshold, PROFILES["asymmetric"].engagement_threshold) == (
        0.9,
        0.6,
    )
    assert (PROFILES["low"].motivation_threshold, PROFILES["low"].engagement_threshold) == (0.9, 0.9)


@pytest.mark.parametrize("action", list(Action))
def test_engagement_and_motivation_fall_whatever_the_robot_does(action):
    d = mean_change(action, (0.5, 0.5, 0.5))
    # The variable the action does not raise falls by the decay, in expectation.
    if action is not Action.ENCOURAGEMENT:
        assert d[2] == pytest.approx(-D.decay_mean, abs=0.002)
    if action is not Action.WAVING:
        assert d[1] == pytest.approx(-D.decay_mean, abs=0.002)


def test_encouragement_raises_motivation():
    d = mean_change(Action.ENCOURAGEMENT, (0.5, 0.5, 0.5))
    assert d[2] == pytest.approx(D.boost_mean - D.decay_mean, abs=0.003)
    assert d[0] == 0.0  # performance only moves on a proposition


def test_waving_raises_engagement():
    d = mean_change(Action.WAVING, (0.5, 0.5, 0.5))
    assert d[1] == pytest.approx(D.boost_mean - D.decay_mean, abs=0.003)
    assert d[0] == 0.0


def at_or_above(threshold: float) -> float:
    x = np.float32(threshold)
    return float(x) if float(x) >= threshold else float(np.nextafter(x, np.float32(1)))


@pytest.mark.parametrize("profile", ["high", "asymmetric", "low"])
def test_proposition_is_good_at_or_above_both_thresholds(profile):
    p = get_profile(profile)
    # The smallest observable values at or above the thresholds (the state is float32).
    state = (0.5, at_or_above(p.engagement_threshold), at_or_above(p.motivation_threshold))
    d = mean_change(Action.PROPOSITION, state, profile)
    assert d[0] == pytest.approx(D.learn_mean * (1 - 0.5), abs=0.0005)


@pytest.mark.parametrize(
    ("profile", "engagement", "motivation"),
    [("high", 0.59, 0.9), ("high", 0.9, 0.59), ("asymmetric", 0.95, 0.89), ("low", 0.89, 0.95)],
)
def test_proposition_is_bad_below_either_threshold(profile, engagement, motivation):
    d = mean_change(Action.PROPOSITION, (0.5, engagement, motivation), profile)
    assert d[0] == pytest.approx(-D.learn_mean * 0.5, abs=0.0005)


def test_amplitudes_are_random():
    env = ChildEnv("high")
    changes = set()
    for seed in range(20):
        env.reset(seed=seed, options={"state": (0.5, 0.5, 0.5)})
        after, *_ = env.step(int(Action.ENCOURAGEMENT))
        changes.add(float(after[2]))
    assert len(changes) == 20


@pytest.mark.parametrize("action", list(Action))
def test_values_stay_in_the_unit_interval(action):
    env = ChildEnv("low")
    for start in [(1.0, 1.0, 1.0), (0.0, 0.0, 0.0)]:
        env.reset(seed=1, options={"state": start})
        for _ in range(200):
            obs, _reward, terminated, truncated, _info = env.step(int(action))
            assert env.observation_space.contains(obs)
            assert not terminated and not truncated


def test_reward_is_the_change_in_performance():
    env = ChildEnv("high")
    obs, _ = env.reset(seed=3, options={"state": (0.5, 0.9, 0.9)})
    after, reward, *_ = env.step(int(Action.PROPOSITION))
    assert reward == pytest.approx(float(after[0]) - float(obs[0]))
    assert reward > 0


def trajectory(env: ChildEnv, actions) -> np.ndarray:
    return np.array([env.step(a)[0] for a in actions])


def test_same_seed_and_actions_give_bit_identical_trajectories():
    actions = np.random.default_rng(0).integers(3, size=300).tolist()
    a, b = ChildEnv("asymmetric"), ChildEnv("asymmetric")
    a.reset(seed=42)
    b.reset(seed=42)
    ta, tb = trajectory(a, actions), trajectory(b, actions)
    assert ta.tobytes() == tb.tobytes()
    c = ChildEnv("asymmetric")
    c.reset(seed=43)
    assert trajectory(c, actions).tobytes() != ta.tobytes()


def test_save_and_restore_continue_bit_for_bit():
    actions = np.random.default_rng(1).integers(3, size=200).tolist()
    env = ChildEnv(ChildProfile(0.7, 0.4), dynamics=ChildDynamics(decay_mean=0.03))
    env.reset(seed=7)
    trajectory(env, actions[:100])
    saved = json.loads(json.dumps(env.get_state()))  # must survive JSON, as in the database
    rest = trajectory(env, actions[100:])

    fresh = ChildEnv("high")
    fresh.reset(seed=999)
    fresh.set_state(saved)
    assert fresh.profile == ChildProfile(0.7, 0.4)
    assert fresh.dynamics.decay_mean == 0.03
    assert trajectory(fresh, actions[100:]).tobytes() == rest.tobytes()


@pytest.mark.parametrize("bad", [-0.1, 1.1, float("nan"), "0.5", True])
def test_thresholds_must_be_in_the_unit_interval(bad):
    with pytest.raises(ValueError, match="must be a number in"):
        ChildProfile(bad, 0.5)


def test_unknown_profile_is_named():
    with pytest.raises(ValueError, match="unknown child profile 'medium'.*high, asymmetric, low"):
        ChildEnv("medium")


def test_bad_initial_state_and_max_steps_are_refused():
    env = ChildEnv()
    with pytest.raises(ValueError, match="3 values in"):
        env.reset(seed=0, options={"state": (0.5, 2.0, 0.5)})
    with pytest.raises(ValueError, match="max_steps"):
        ChildEnv(max_steps=0)


def test_max_steps_truncates():
    env = ChildEnv(max_steps=5)
    env.reset(seed=0)
    flags = [env.step(0)[3] for _ in range(5)]
    assert flags == [False, False, False, False, True]
