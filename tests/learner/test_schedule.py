"""How many updates a decision gets, and when the replay draws by recency: read off the surprise rate."""

from __future__ import annotations

import numpy as np

from app.learner import make_learner
from tests.learner.conftest import proposals, stream


def noisy_stream(n: int, flip: float, seed: int = 3) -> list[tuple[np.ndarray, int]]:
    """The rule's stream with a share ``flip`` of the labels replaced at random (a noisy view)."""
    rng = np.random.default_rng(seed)
    return [(obs, int(rng.integers(3)) if rng.random() < flip else a) for obs, a in stream(n, seed=seed)]


def test_on_a_settled_child_the_surprise_rate_is_low_and_nothing_is_gated() -> None:
    from app.engine import run
    from app.sim import ChildEnv
    from app.supervisor import FollowingSupervisor

    learner = make_learner("sparc", seed=0)
    env = ChildEnv("low")
    run(env, learner, FollowingSupervisor(env), 800, seed=0)
    assert learner.surprise_rate < 0.025 < learner.config.noisy_rate  # type: ignore[attr-defined]
    assert learner.replay.half_life == 0  # type: ignore[attr-defined]


def test_where_surprises_are_frequent_only_a_confident_surprise_gets_extra_updates() -> None:
    learner = make_learner("sparc", seed=0, tree_decisions=0, linear_decisions=0, moving_rate=0.025)
    proposals(learner, noisy_stream(400, flip=0.5))
    assert learner.surprise_rate > learner.config.noisy_rate  # type: ignore[attr-defined]
    assert learner.replay.half_life == learner.config.half_life  # the child "moves": by recency
    counted = []
    for obs, action in noisy_stream(200, flip=0.5, seed=4):
        proposal = learner.propose(obs)
        before = learner.updates  # type: ignore[attr-defined]
        due = (learner.decisions + 1) % learner.config.update_every == 0  # type: ignore[attr-defined]
        learner.learn(obs, action)
        if proposal.action != action:
            counted.append((learner.updates - before - int(due), proposal.confidence))  # type: ignore[attr-defined]
    sure = learner.config.change_confident  # type: ignore[attr-defined]
    assert counted and all(extra == (8 if confidence >= sure else 0) for extra, confidence in counted)
    assert any(extra == 0 for extra, _ in counted)


def test_the_surprise_rate_round_trips() -> None:
    learner = make_learner("sparc", seed=0, moving_rate=0.025)
    proposals(learner, noisy_stream(150, flip=0.5))
    again = make_learner("sparc", seed=1)
    again.load_state_dict(learner.state_dict())
    assert again.surprise_rate == learner.surprise_rate  # type: ignore[attr-defined]
    assert again.replay.half_life == learner.replay.half_life  # type: ignore[attr-defined]


def test_as_prior_starts_the_surprise_rate_again() -> None:
    learner = make_learner("sparc", seed=0, moving_rate=0.025)
    proposals(learner, noisy_stream(300, flip=0.5))
    assert learner.surprise_rate > learner.config.noisy_rate  # type: ignore[attr-defined]
    learner.as_prior()  # type: ignore[attr-defined]
    assert learner.surprise_rate == 0.0 and learner.replay.half_life == 0  # type: ignore[attr-defined]
