"""The sparc learner follows a drifting child: the drift detector and the age input it turns on."""

from __future__ import annotations

import pytest
import torch

from app.learner import make_learner
from app.learner.settings import SparcConfig
from tests.learner.conftest import proposals, round_trip, stream

DRIFT = {"age_input": 100, "drift_on": 0.035, "drift_off": 0.0, "drift_window": 250, "drift_warmup": 400}


def supervised(learner, child: str, steps: int, *, drift: bool, seed: int = 0) -> int:
    """Run ``learner`` on ``child`` (its thresholds drifting by 0.2 over 1,000 steps if ``drift``)
    with the supervisor that follows them; the interventions."""
    from app.engine import run
    from app.sim import ChildEnv, ThresholdDrift, get_profile
    from app.supervisor import FollowingSupervisor

    env = ChildEnv(get_profile(child), drift=ThresholdDrift(0.2, 1000) if drift else None)
    return sum(r.intervened for r in run(env, learner, FollowingSupervisor(env), steps, seed=seed))


def test_without_age_input_the_networks_see_three_inputs() -> None:
    assert make_learner("sparc", seed=0, age_input=0).net.inputs == 3  # type: ignore[attr-defined]
    assert make_learner("sparc", seed=0, **DRIFT).net.inputs == 4  # type: ignore[attr-defined]


def test_a_state_saved_before_the_age_input_loads_with_three_inputs() -> None:
    old = make_learner("sparc", seed=0, age_input=0)
    proposals(old, stream(200))
    state = round_trip(old)
    for key in ("age_input", "drift_on", "drift_off", "drift_window", "drift_warmup"):
        del state["config"][key]
    del state["drift"]
    again = make_learner("sparc", seed=1)
    again.load_state_dict(state)
    assert again.config.age_input == 0 and again.net.inputs == 3  # type: ignore[attr-defined]
    obs, _ = stream(1, seed=5)[0]
    assert again.propose(obs).scores == pytest.approx(old.propose(obs).scores, abs=1e-6)


def test_a_drifting_child_is_detected_and_a_settled_one_is_not() -> None:
    drifting = make_learner("sparc", seed=0, **DRIFT)
    supervised(drifting, "high", 700, drift=True)
    assert drifting.drift.drift_detected  # type: ignore[attr-defined]
    settled = make_learner("sparc", seed=0, **DRIFT)
    supervised(settled, "low", 700, drift=False)
    assert not settled.drift.drift_detected  # type: ignore[attr-defined]


def test_until_a_drift_is_detected_the_learner_is_the_one_without_an_age() -> None:
    """The age's weights start at 0 and the age is 0 until the detector fires: the same
    proposals, and the same weights on the three inputs, as a learner without the age input."""
    plain = make_learner("sparc", seed=0, age_input=0)
    aged = make_learner("sparc", seed=0, **{**DRIFT, "drift_warmup": 10_000})
    pairs = stream(300)
    made = proposals(plain, pairs), proposals(aged, pairs)
    assert [p.action for p in made[0]] == [p.action for p in made[1]]
    w1 = aged.net.params["w1"]  # type: ignore[attr-defined]
    assert torch.allclose(w1[:, :3], plain.net.params["w1"], atol=1e-5)  # type: ignore[attr-defined]
    assert not w1[:, 3].any()


def test_learning_without_proposals_counts_no_override() -> None:
    """A retraining (learn without propose) is no supervised session: the detector sees nothing."""
    learner = make_learner("sparc", seed=0, **{**DRIFT, "drift_warmup": 0})
    for obs, action in stream(300):
        learner.learn(obs, (action + 1) % 3)
    assert learner.drift.seen == 0 and not learner.drift.drift_detected  # type: ignore[attr-defined]


def test_the_age_input_lowers_the_drifting_childs_interventions() -> None:
    """Two seeds of the drifting ``high`` child (on the bench, 20 seeds: 5.6 -> 3.4 % in the last 200)."""

    def total(config: dict) -> int:
        return sum(
            supervised(make_learner("sparc", seed=s, **config), "high", 1000, drift=True, seed=s)
            for s in (1, 2)
        )

    assert total(DRIFT) < total({"age_input": 0})


def test_the_detector_round_trips_and_as_prior_restarts_it() -> None:
    learner = make_learner("sparc", seed=0, **DRIFT)
    supervised(learner, "high", 600, drift=True)
    again = make_learner("sparc", seed=0, **DRIFT)
    again.load_state_dict(round_trip(learner))
    assert again.drift.state_dict() == learner.drift.state_dict()  # type: ignore[attr-defined]
    obs, _ = stream(1)[0]
    assert again.propose(obs).scores == pytest.approx(learner.propose(obs).scores, abs=1e-6)
    learner.as_prior()  # type: ignore[attr-defined]
    assert not learner.drift.drift_detected and learner.drift.seen == 0  # type: ignore[attr-defined]


def test_drift_off_above_drift_on_is_refused() -> None:
    with pytest.raises(ValueError, match="drift_off"):
        SparcConfig(drift_on=0.02, drift_off=0.03)


def test_the_networks_take_fewer_columns_than_inputs_as_zeros() -> None:
    from app.learner.ensemble import Ensemble

    net = Ensemble(2, 8, 4)
    net.initialise(1.0, torch.Generator().manual_seed(0))
    net.params["w1"][:, 3].uniform_(-1.0, 1.0, generator=torch.Generator().manual_seed(1))  # an age learnt
    x = torch.rand((2, 16, 3), generator=torch.Generator().manual_seed(2))
    onehot = torch.eye(3)[torch.randint(0, 3, (2, 16), generator=torch.Generator().manual_seed(3))]
    padded = torch.cat((x, torch.zeros((2, 16, 1))), dim=2)
    assert torch.allclose(net.logits(x), net.logits(padded), atol=1e-6)
    net.backward(padded, onehot)
    full = net.grad.clone()
    net.backward(x, onehot)
    assert torch.allclose(net.grad, full, atol=1e-6)
    assert not net.grads["w1"][:, 3].any()
