"""Fixtures for the learner tests: a fixed labelled set and a short supervised run."""

from __future__ import annotations

import numpy as np
import pytest

from app.supervisor import paper_rule


def rule(obs: np.ndarray, motivation: float = 0.5, engagement: float = 0.5) -> int:
    """The paper's rule with thresholds 0.5 (the learners under test must not know it)."""
    return int(paper_rule(obs, motivation, engagement))


@pytest.fixture
def labelled_set() -> tuple[np.ndarray, np.ndarray]:
    """States on a fixed grid (performance varies too) labelled by the rule, thresholds 0.5."""
    grid = np.linspace(0.05, 0.95, 8)
    perf = np.array([0.2, 0.8])
    states = np.array([(p, e, m) for p in perf for e in grid for m in grid], dtype=np.float32)
    labels = np.array([rule(s) for s in states])
    return states, labels


def train(learner, states: np.ndarray, labels: np.ndarray, passes: int, seed: int = 0) -> None:
    """``passes`` shuffled passes of learn() over the set."""
    rng = np.random.default_rng(seed)
    for _ in range(passes):
        for i in rng.permutation(len(states)):
            learner.learn(states[i], int(labels[i]))


def accuracy(learner, states: np.ndarray, labels: np.ndarray) -> float:
    """The fraction of the set whose proposal equals the label."""
    return float(np.mean([learner.propose(s).action == y for s, y in zip(states, labels, strict=True)]))


def stream(n: int, seed: int = 1) -> list[tuple[np.ndarray, int]]:
    """A fixed stream of (observation, executed action) pairs labelled by the rule."""
    rng = np.random.default_rng(seed)
    states = rng.random((n, 3), dtype=np.float32)
    return [(s, rule(s)) for s in states]


def proposals(learner, pairs: list[tuple[np.ndarray, int]]) -> list:
    """Propose then learn along ``pairs``, as the engine does; the proposals made."""
    made = []
    for obs, action in pairs:
        made.append(learner.propose(obs))
        learner.learn(obs, action)
    return made


def first_interventions(config: dict, *, steps: int = 100, seeds: int = 3, child: str = "low") -> int:
    """Interventions of ``sparc`` learners of this config over their first ``steps`` steps through
    the engine, with the supervisor that follows the child, summed over ``seeds`` seeds."""
    from app.engine import run
    from app.learner import make_learner
    from app.sim import ChildEnv
    from app.supervisor import FollowingSupervisor

    total = 0
    for seed in range(seeds):
        env = ChildEnv(child)
        learner = make_learner("sparc", seed=seed, **config)
        total += sum(r.intervened for r in run(env, learner, FollowingSupervisor(env), steps, seed))
    return total


def round_trip(learner):
    """The learner's state through ``torch.save`` / ``torch.load`` (what storage will do)."""
    import io

    import torch

    buffer = io.BytesIO()
    torch.save(learner.state_dict(), buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)
