"""The input standardiser (app/learner/inputs.py), through its own API."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from app.learner.inputs import Standardiser


def test_it_standardises_by_the_running_mean_and_deviation() -> None:
    states = np.random.default_rng(0).random((500, 3))
    inputs = Standardiser()
    for s in states:
        inputs.add(s.tolist())
    out = inputs.standardise(states)
    np.testing.assert_allclose(out.mean(axis=0), 0.0, atol=1e-6)  # offsets and scales are float32
    np.testing.assert_allclose(out.std(axis=0), 1.0, atol=1e-6)
    tensor = inputs(torch.from_numpy(states[:5].astype(np.float32))).double().numpy()
    np.testing.assert_allclose(tensor, out[:5], atol=1e-5)


def test_a_replay_row_s_one_hot_part_passes_through() -> None:
    inputs = Standardiser()
    for v in (0.2, 0.4, 0.6):
        inputs.add([v, v, v])
    row = torch.tensor([[0.4, 0.4, 0.4, 0.0, 1.0, 0.0]])
    out = inputs(row)
    assert out[0, :3].abs().max() < 1e-6 and out[0, 3:].tolist() == [0.0, 1.0, 0.0]


def test_the_floor_keeps_an_input_that_barely_moves_from_being_blown_up() -> None:
    inputs = Standardiser(floor=0.02)
    for v in (0.5, 0.5001, 0.4999):
        inputs.add([v, 0.1 * v, v])
    assert inputs.standardise(np.array([[0.52, 0.05, 0.5]]))[0, 0] == pytest.approx(1.0, rel=1e-3)


def test_shorten_keeps_mean_and_deviation_and_lets_new_states_count_more() -> None:
    long, short = Standardiser(), Standardiser()
    for s in np.random.default_rng(1).random((400, 3)):
        long.add(s.tolist())
        short.add(s.tolist())
    short.shorten(10)
    probe = np.array([[0.3, 0.6, 0.9]])
    np.testing.assert_allclose(short.standardise(probe), long.standardise(probe), rtol=1e-12)
    for _ in range(20):
        long.add([0.9, 0.9, 0.9])
        short.add([0.9, 0.9, 0.9])
    assert short.mean[0] > long.mean[0] + 0.2


def test_disabled_it_is_the_identity_and_counts_nothing() -> None:
    inputs = Standardiser(enabled=False)
    inputs.add([0.1, 0.2, 0.3])
    x = torch.tensor([0.1, 0.2, 0.3])
    assert inputs(x) is x and inputs.count == 0


def test_a_state_dict_round_trip_standardises_the_same() -> None:
    inputs = Standardiser()
    for s in np.random.default_rng(2).random((50, 3)):
        inputs.add(s.tolist())
    again = Standardiser()
    again.load_state_dict(inputs.state_dict())
    probe = np.random.default_rng(3).random((4, 3))
    assert np.array_equal(again.standardise(probe), inputs.standardise(probe))
