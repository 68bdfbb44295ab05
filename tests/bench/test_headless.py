"""bench.headless on tiny sizes; the numpy floor does the paper learner's arithmetic."""

from __future__ import annotations

import numpy as np
import torch

from app.learner import make_learner
from bench.headless import NumpyPaperStep, breakdown, numpy_floor_speed, session_speed


def test_numpy_floor_is_the_paper_update() -> None:
    learner = make_learner("paper", seed=0)
    floor = NumpyPaperStep(0)
    floor.w1 = learner.net.fc1.weight.detach().numpy().astype(np.float64).copy()
    floor.c1 = learner.net.fc1.bias.detach().numpy().astype(np.float64).copy()
    floor.w2 = learner.net.fc2.weight.detach().numpy().astype(np.float64).copy()
    floor.c2 = learner.net.fc2.bias.detach().numpy().astype(np.float64).copy()
    state = [0.3, 0.4, 0.8]  # motivation above 0.6, engagement below: the rule waves
    floor.state = list(state)
    floor.step()
    obs = np.array(state, dtype=np.float32)
    learner.propose(obs)
    learner.learn(obs, 1)
    np.testing.assert_allclose(floor.w1, learner.net.fc1.weight.numpy(), atol=1e-5)
    np.testing.assert_allclose(floor.w2, learner.net.fc2.weight.numpy(), atol=1e-5)
    np.testing.assert_allclose(floor.c2, learner.net.fc2.bias.numpy(), atol=1e-5)


def test_numpy_floor_state_stays_in_range() -> None:
    s = NumpyPaperStep(1)
    overrides = sum(s.step() for _ in range(300))
    assert all(0.0 <= v <= 1.0 for v in s.state)
    assert 0 < overrides < 300


def test_speeds_and_breakdown() -> None:
    torch.set_num_threads(1)
    rate, rates = numpy_floor_speed(50, repeats=1)
    assert rate > 0 and len(rates) == 1
    rate, _ = session_speed("random", 60, repeats=1)
    assert rate > 0
    b = breakdown("paper", 40)
    assert b.propose > 0 and b.learn > 0 and b.env > 0 and b.total > 0
    assert b.engine >= 0
