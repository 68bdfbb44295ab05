"""The supervised loop: every condition, time-outs, replay, any Gymnasium env."""

from __future__ import annotations

import itertools
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from app.domain import Decision, Proposal
from app.engine import Interaction, StepRecord, run
from app.learner import make_learner
from app.sim import ChildEnv
from app.supervisor import ScriptedSupervisor


class CountingLearner:
    """A learner that always proposes one action and counts what it is taught."""

    name = "counting"

    def __init__(self, action: int = 2) -> None:
        self.action = action
        self.taught: list[int] = []

    def propose(self, obs: np.ndarray) -> Proposal:
        scores = tuple(1.0 if a == self.action else -1.0 for a in range(3))
        return Proposal(self.action, scores, 0.75)

    def learn(self, obs: np.ndarray, executed_action: int) -> None:
        self.taught.append(executed_action)

    def state_dict(self) -> dict[str, Any]:
        return {"taught": list(self.taught)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.taught = list(state["taught"])


def supervised_run(steps=200, seed=0, learner=None, supervisor=None):
    sup = supervisor or ScriptedSupervisor(0.6, 0.6)
    return run(ChildEnv("high"), learner or make_learner("random", seed=seed), sup, steps, seed=seed)


def test_supervised_runs_the_supervisors_action_and_counts_interventions():
    sup = ScriptedSupervisor(0.6, 0.6)
    records = supervised_run(supervisor=sup)
    assert [r.step for r in records] == list(range(200))
    for r in records:
        wanted = sup.policy(np.array(r.state))
        assert r.executed_action == wanted == r.supervisor_action
        assert r.intervened == (r.proposed_action != wanted)
        assert r.decision == ("overridden" if r.intervened else "accepted")
    # The state after one step is the state the next proposal is made on.
    for a, b in itertools.pairwise(records):
        assert a.state_after == b.state
    assert 0 < sum(r.intervened for r in records) < 200


def test_supervised_learner_learns_the_executed_actions():
    learner = CountingLearner(action=2)
    records = supervised_run(steps=50, learner=learner)
    assert learner.taught == [r.executed_action for r in records]


def test_a_missed_countdown_runs_the_proposal():
    records = supervised_run(steps=20, supervisor=lambda obs, proposed: None)
    assert all(r.decision == "timed_out" for r in records)
    assert all(r.executed_action == r.proposed_action and not r.intervened for r in records)
    assert all(r.supervisor_action is None for r in records)


def test_decisions_carry_their_response_time():
    records = supervised_run(steps=5, supervisor=lambda obs, p: Decision(0, 812.5))
    assert [r.response_time_ms for r in records] == [812.5] * 5
    assert all(r.executed_action == 0 for r in records)


def test_unsupervised_runs_the_proposal_and_counts_disagreements():
    sup = ScriptedSupervisor(0.6, 0.6)
    learner = CountingLearner(action=1)
    records = run(ChildEnv("high"), learner, sup, 100, seed=1, condition="unsupervised")
    assert all(r.executed_action == 1 == r.proposed_action for r in records)
    assert all(r.decision == "autonomous" for r in records)
    assert [r.intervened for r in records] == [sup.policy(np.array(r.state)) != 1 for r in records]
    assert learner.taught == [1] * 100  # it learns from what ran: its own actions


def test_autonomous_freezes_the_learner():
    learner = CountingLearner(action=0)
    records = run(ChildEnv("high"), learner, ScriptedSupervisor(), 30, seed=2, condition="autonomous")
    assert learner.taught == []
    assert all(r.executed_action == 0 for r in records)
    assert any(r.intervened for r in records)  # disagreements are still counted
    alone = run(ChildEnv("high"), CountingLearner(0), None, 10, seed=2, condition="autonomous")
    assert not any(r.intervened for r in alone)


def test_random_baseline_unsupervised_performance_falls_and_interventions_grow():
    records = run(
        ChildEnv("high"),
        make_learner("random", seed=3),
        ScriptedSupervisor(),
        600,
        seed=3,
        condition="unsupervised",
    )
    perf = np.array([r.state_after[0] for r in records])
    inter = np.cumsum([r.intervened for r in records])
    assert perf[-1] < perf[0]
    # Interventions grow steadily: each third of the run adds a similar number.
    thirds = np.diff(inter[[0, 199, 399, 599]])
    assert thirds.min() > 0.7 * thirds.max()


@pytest.mark.parametrize("profile", ["high", "asymmetric", "low"])
def test_scripted_supervision_raises_performance_on_every_profile(profile):
    env = ChildEnv(profile)
    p = env.profile
    records = run(
        env,
        make_learner("random", seed=0),
        ScriptedSupervisor(p.motivation_threshold, p.engagement_threshold),
        400,
        seed=0,
    )
    assert records[-1].state_after[0] > records[0].state[0] + 0.1


def test_same_seeds_give_identical_records():
    assert supervised_run(seed=5) == supervised_run(seed=5)
    assert supervised_run(seed=5) != supervised_run(seed=6)


def test_replay_rebuilds_the_interaction_exactly():
    records = supervised_run(steps=120, seed=4)
    again = Interaction(ChildEnv("high"), make_learner("random", seed=4))
    again.reset(seed=4)
    replayed = [again.replay(r) for r in records[:80]]
    assert replayed == records[:80]
    # ...and continuing gives what the uninterrupted run gave.
    sup = ScriptedSupervisor(0.6, 0.6)
    assert [again.step(sup) for _ in range(40)] == records[80:]


def test_replay_detects_a_divergent_log():
    records = supervised_run(steps=10, seed=4)
    other = Interaction(ChildEnv("high"), make_learner("random", seed=99))
    other.reset(seed=4)
    with pytest.raises(ValueError, match=r"diverged|at step"):
        for r in records:
            other.replay(r)


def test_propose_is_idempotent_until_decided():
    inter = Interaction(ChildEnv("high"), make_learner("random", seed=0))
    inter.reset(seed=0)
    first = inter.propose()
    assert inter.propose() is first and inter.pending is first
    record = inter.decide(None)
    assert record.proposed_action == first.action
    assert inter.pending is None and inter.step_index == 1


class TinyEnv(gym.Env):
    """Any env with a 3-value Box observation and 3 discrete actions works."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(-5, 5, (3,), np.float32)
        self.action_space = gym.spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.np_random.normal(size=3).astype(np.float32), {}

    def step(self, action):
        obs = self.np_random.normal(size=3).astype(np.float32)
        return obs, float(action), False, bool(self.np_random.random() < 0.05), {}


def test_works_with_any_three_by_three_gymnasium_env():
    records = run(TinyEnv(), make_learner("random", seed=0), lambda obs, p: int(obs[0] > 0), 100, seed=0)
    assert len(records) == 100
    assert all(isinstance(r, StepRecord) for r in records)
    assert all(r.executed_action == int(r.state[0] > 0) for r in records)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="steps must be positive"):
        supervised_run(steps=0)
    with pytest.raises(ValueError, match="unknown condition"):
        Interaction(ChildEnv(), make_learner("random"), condition="free")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="supervisor returned action 7"):
        supervised_run(steps=1, supervisor=lambda obs, p: 7)
    with pytest.raises(ValueError, match="needs a supervisor"):
        run(ChildEnv(), make_learner("random"), None, 5, seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        Interaction(ChildEnv(), make_learner("random")).propose()


def test_an_interaction_can_carry_on_autonomously():
    learner = CountingLearner(action=1)
    inter = Interaction(ChildEnv("high"), learner)
    inter.reset(seed=0)
    sup = ScriptedSupervisor()
    supervised = [inter.step(sup) for _ in range(10)]
    inter.set_condition("autonomous")
    autonomous = [inter.step(sup) for _ in range(10)]
    assert len(learner.taught) == 10
    assert supervised[-1].state_after == autonomous[0].state
    assert [r.step for r in autonomous] == list(range(10, 20))
    assert all(r.executed_action == 1 for r in autonomous)
    with pytest.raises(ValueError, match="unknown condition"):
        inter.set_condition("free")  # type: ignore[arg-type]


def test_snapshot_and_restore_continue_bit_for_bit():
    import pickle

    sup = ScriptedSupervisor()
    a = Interaction(ChildEnv("low"), make_learner("paper", seed=1))
    a.reset(seed=1)
    for _ in range(50):
        a.step(sup)
    saved = pickle.loads(pickle.dumps(a.snapshot()))
    rest = [a.step(sup) for _ in range(50)]
    b = Interaction(ChildEnv("low"), make_learner("paper", seed=77))
    b.reset(seed=77)
    b.restore(saved)
    assert [b.step(sup) for _ in range(50)] == rest
    b.propose()
    with pytest.raises(RuntimeError, match="pending proposal"):
        b.snapshot()
    with pytest.raises(TypeError, match="cannot save its state"):
        tiny = Interaction(TinyEnv(), make_learner("random"))
        tiny.reset(seed=0)
        tiny.snapshot()


class ForgettingLearner(CountingLearner):
    """A counting learner that can forget: it records when and what it was told to forget."""

    def __init__(self) -> None:
        super().__init__()
        self.events: list[tuple[str, int]] = []

    def learn(self, obs: np.ndarray, executed_action: int) -> None:
        super().learn(obs, executed_action)
        self.events.append(("learn", executed_action))

    def forget(self, obs: np.ndarray, executed_action: int) -> bool:
        self.events.append(("forget", executed_action))
        return True


def test_an_excluded_step_is_forgotten_just_before_the_next_learning() -> None:
    learner = ForgettingLearner()
    it = Interaction(ChildEnv("high"), learner)
    it.reset(seed=0)
    records = [it.step(lambda obs, p, a=a: a) for a in (0, 1, 0)]
    assert it.forgets
    it.propose()  # the next proposal is shown before the supervisor takes back step 1
    assert it.exclude(records[1]) and it.exclude(records[0])
    assert it.forgetting == (1, 0)
    assert learner.events[-1] == ("learn", 0)  # nothing forgotten yet
    it.step(lambda obs, p: 2)
    # In step order, then the new decision's learning.
    assert learner.events[-3:] == [("forget", 0), ("forget", 1), ("learn", 2)]
    assert it.forgetting == ()


def test_what_cannot_be_forgotten_is_not_queued() -> None:
    it = Interaction(ChildEnv("high"), CountingLearner())
    it.reset(seed=0)
    record = it.step(lambda obs, p: 0)
    assert not it.forgets and not it.exclude(record) and it.forgetting == ()
    frozen = Interaction(ChildEnv("high"), ForgettingLearner(), condition="autonomous")
    frozen.reset(seed=0)
    record = frozen.step(None)
    assert not frozen.exclude(record)  # a frozen learner learnt nothing from it
    with pytest.raises(ValueError, match="step 1 has not run yet"):
        frozen.exclude(replace(record, step=1))


def test_no_snapshot_while_a_forgetting_is_queued() -> None:
    it = Interaction(ChildEnv("high"), ForgettingLearner())
    it.reset(seed=0)
    record = it.step(lambda obs, p: 0)
    it.exclude(record)
    with pytest.raises(RuntimeError, match="pending proposal or exclusion"):
        it.snapshot()
