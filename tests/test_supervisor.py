"""Supervisors: the paper's rule and the imperfect variants."""

from __future__ import annotations

import numpy as np
import pytest

from app.domain import Action, Decision
from app.supervisor import ImperfectSupervisor, ScriptedSupervisor

ENC, WAV, PROP = int(Action.ENCOURAGEMENT), int(Action.WAVING), int(Action.PROPOSITION)


@pytest.mark.parametrize(
    ("engagement", "motivation", "expected"),
    [
        (0.9, 0.59, ENC),  # motivation first
        (0.1, 0.59, ENC),  # ... even when engagement is low too
        (0.59, 0.6, WAV),  # motivation at the threshold is enough; engagement below
        (0.6, 0.6, PROP),  # both at the thresholds: a proposition
        (1.0, 1.0, PROP),
    ],
)
def test_scripted_rule(engagement, motivation, expected):
    sup = ScriptedSupervisor(0.6, 0.6)
    obs = np.array([0.5, engagement, motivation], dtype=np.float32)
    assert sup(obs, PROP) == expected
    assert sup(obs, ENC) == expected  # the proposal does not sway it


def test_scripted_uses_its_own_thresholds():
    sup = ScriptedSupervisor(motivation_threshold=0.9, engagement_threshold=0.6)
    assert sup(np.array([0, 0.7, 0.85], dtype=np.float32), PROP) == ENC
    assert sup(np.array([0, 0.7, 0.95], dtype=np.float32), ENC) == PROP


def test_scripted_refuses_thresholds_outside_unit_interval():
    with pytest.raises(ValueError, match="motivation_threshold"):
        ScriptedSupervisor(1.2, 0.5)


def observations(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).random((n, 3)).astype(np.float32)


def test_wrong_actions_at_the_given_rate_and_never_the_right_one_when_wrong():
    base = ScriptedSupervisor()
    sup = ImperfectSupervisor(base, wrong_p=0.1, seed=0)
    obs = observations(5000)
    wrong = [sup(o, PROP).action != base.policy(o) for o in obs]
    assert np.mean(wrong) == pytest.approx(0.1, abs=0.015)
    always = ImperfectSupervisor(base, wrong_p=1.0, seed=0)
    assert all(always(o, PROP).action != base.policy(o) for o in obs[:500])


def test_missed_countdowns_return_no_action():
    sup = ImperfectSupervisor(ScriptedSupervisor(), miss_p=0.1, seed=1)
    answers = [sup(o, PROP) for o in observations(5000)]
    assert np.mean([a.action is None for a in answers]) == pytest.approx(0.1, abs=0.015)
    assert all(isinstance(a, Decision) for a in answers)


def test_response_time_distribution_and_late_answers_miss():
    sup = ImperfectSupervisor(ScriptedSupervisor(), rt_median_ms=800, rt_sigma=0.4, seed=2)
    rts = [sup(o, PROP).response_time_ms for o in observations(4000)]
    assert np.median(rts) == pytest.approx(800, rel=0.05)
    slow = ImperfectSupervisor(ScriptedSupervisor(), rt_median_ms=3000, rt_sigma=0.3, countdown_s=3.0, seed=3)
    misses = np.mean([slow(o, PROP).action is None for o in observations(4000)])
    assert misses == pytest.approx(0.5, abs=0.05)  # half the answers come after the median, 3 s


def test_imperfect_supervisor_is_seeded():
    a = ImperfectSupervisor(ScriptedSupervisor(), wrong_p=0.3, miss_p=0.2, seed=5)
    b = ImperfectSupervisor(ScriptedSupervisor(), wrong_p=0.3, miss_p=0.2, seed=5)
    obs = observations(300)
    assert [a(o, PROP) for o in obs] == [b(o, PROP) for o in obs]


@pytest.mark.parametrize(
    "kwargs", [{"wrong_p": 1.5}, {"miss_p": -0.1}, {"countdown_s": 0}, {"rt_median_ms": 0}]
)
def test_imperfect_supervisor_refuses_bad_settings(kwargs):
    with pytest.raises(ValueError):
        ImperfectSupervisor(ScriptedSupervisor(), **kwargs)
