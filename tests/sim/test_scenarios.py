"""Scenarios: a child whose thresholds change during a session, and children of other dynamics."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.domain import Action, InvalidSpec, ProfileName, SessionSpec
from app.engine import run
from app.experiment import build_specs, run_one
from app.learner import make_learner
from app.sessions.build import build_interaction, resume_interaction
from app.sim import DYNAMICS, ChildDynamics, ChildEnv, ProfileChange, get_dynamics, get_profile
from app.store import Store
from app.supervisor import FollowingSupervisor, ScriptedSupervisor

LOW, HIGH = get_profile("low"), get_profile("high")


def test_the_profile_changes_at_its_step_and_reset_starts_again_from_the_first():
    env = ChildEnv(LOW, change=ProfileChange(3, HIGH))
    env.reset(seed=0)
    seen = []
    for _ in range(5):
        seen.append(env.profile.name)
        env.step(int(Action.ENCOURAGEMENT))
    assert seen == ["low", "low", "low", "high", "high"]
    env.reset(seed=0)
    assert env.profile == LOW


def test_a_proposition_is_judged_by_the_thresholds_of_the_child_now():
    # e = m = 0.7: good for the high child (0.6), bad for the low one (0.9)
    env = ChildEnv(LOW, change=ProfileChange(1, HIGH))
    env.reset(seed=0, options={"state": (0.5, 0.7, 0.7)})
    *_, info = env.step(int(Action.PROPOSITION))
    assert info["good_proposition"] is False and info["profile"] == "high"  # judged as low
    env.reset(seed=0, options={"state": (0.5, 0.7, 0.7)})
    env.step(int(Action.ENCOURAGEMENT))
    env._state = np.array([0.5, 0.7, 0.7])  # the same state, now after the change
    *_, info = env.step(int(Action.PROPOSITION))
    assert info["good_proposition"] is True


def test_the_following_supervisor_uses_the_new_thresholds_from_the_change_on():
    env = ChildEnv(LOW, change=ProfileChange(50, HIGH))
    records = run(env, make_learner("random", seed=1), FollowingSupervisor(env), 100, seed=1)
    low, high = ScriptedSupervisor(0.9, 0.9), ScriptedSupervisor(0.6, 0.6)
    for r in records:
        rule = low if r.step < 50 else high
        assert r.executed_action == rule.policy(np.array(r.state))


def test_state_round_trip_keeps_the_change():
    env = ChildEnv(LOW, change=ProfileChange(5, HIGH), dynamics=get_dynamics("coupled"))
    env.reset(seed=3)
    for _ in range(3):
        env.step(0)
    saved = json.loads(json.dumps(env.get_state()))
    other = ChildEnv("asymmetric")
    other.set_state(saved)
    for _ in range(6):
        a, b = env.step(1), other.step(1)
        assert np.array_equal(a[0], b[0]) and env.profile == other.profile
    assert other.profile == HIGH and other.dynamics == DYNAMICS["coupled"]


@pytest.mark.parametrize("at", [-1, 2.5, True])
def test_a_bad_change_is_refused(at):
    with pytest.raises(ValueError, match="non-negative integer"):
        ProfileChange(at, HIGH)


def test_default_dynamics_are_unchanged_and_unknown_ones_named():
    assert get_dynamics("default") == ChildDynamics()
    with pytest.raises(ValueError, match="unknown child dynamics 'calm': expected one of default"):
        get_dynamics("calm")


def test_a_coupled_child_loses_motivation_faster_when_engagement_is_low():
    def fall(engagement: float, dynamics: ChildDynamics) -> float:
        env, total = ChildEnv("high", dynamics=dynamics), 0.0
        for seed in range(400):
            env.reset(seed=seed, options={"state": (0.5, engagement, 0.8)})
            total += 0.8 - float(env.step(int(Action.WAVING))[0][2])
        return total / 400

    coupled = DYNAMICS["coupled"]
    assert fall(0.2, coupled) - fall(0.9, coupled) == pytest.approx(coupled.coupling * 0.7, abs=0.004)
    assert fall(0.2, ChildDynamics()) == pytest.approx(fall(0.9, ChildDynamics()), abs=0.004)


def test_runs_with_a_change_are_labelled_and_supervised_by_the_new_rule():
    (spec,) = build_specs([LOW], "random", 1, 60, baseline=False, change=ProfileChange(30, HIGH))
    assert spec.label == "supervised/low→high/random"
    records = run_one(spec).records
    assert all(
        r.executed_action == ScriptedSupervisor(0.6, 0.6).policy(np.array(r.state)) for r in records[30:]
    )
    with pytest.raises(ValueError, match="must come before the end"):
        build_specs([LOW], "random", 1, 30, change=ProfileChange(30, HIGH))


def test_the_session_spec_carries_a_change_and_refuses_half_of_one():
    spec = SessionSpec(name="c", profile="low", change_at=500, change_to="high").validate()  # type: ignore[arg-type]
    assert spec.change_to is ProfileName.HIGH and spec.change_thresholds == (0.6, 0.6)
    env = build_interaction(spec).env
    assert env.change == ProfileChange(500, HIGH)
    with pytest.raises(InvalidSpec, match="go together"):
        SessionSpec(name="c", change_at=5).validate()
    with pytest.raises(InvalidSpec, match="one of the paper's children"):
        SessionSpec(name="c", change_at=5, change_to="custom").validate()  # type: ignore[arg-type]
    with pytest.raises(InvalidSpec, match="change_at must be greater than or equal to 1, got 0"):
        SessionSpec(name="c", change_at=0, change_to="low").validate()  # type: ignore[arg-type]
    with pytest.raises(InvalidSpec, match="change_to: unknown child profile"):
        SessionSpec(name="c", change_at=5, change_to="medium")  # type: ignore[arg-type]


def test_a_session_with_a_change_is_stored_and_resumes_past_it(store: Store):
    from tests.sessions.helpers import run_session

    spec = SessionSpec(name="c", profile="low", learner="random", change_at=4, change_to="high")  # type: ignore[arg-type]
    info, _records = run_session(store, spec, 8, live=False)
    assert store.get_session(info.id).spec == spec
    resumed = resume_interaction(store, info.id, use_checkpoints=False)
    assert resumed.env.profile == HIGH and resumed.step_index == 8


def test_simulate_with_a_change(tmp_path: Path, capsys):
    args = ["simulate", "-p", "low", "-l", "random", "--seeds", "1", "--steps", "30", "--no-baseline"]
    rc = main([*args, "--change-at", "10", "--change-to", "high", "-o", str(tmp_path), "-q", "--jobs", "1"])
    assert rc == 0 and "low→high" in capsys.readouterr().out
    rc = main([*args, "--change-at", "10", "-o", str(tmp_path / "x"), "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and "--change-at and --change-to go together" in err
    rc = main([*args, "--change-at", "10", "--change-to", "0.5,0.5", "-o", str(tmp_path / "x"), "-q"])
    assert rc == 2 and "unknown child profile '0.5,0.5'" in capsys.readouterr().err
