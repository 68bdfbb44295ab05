"""The replay of decisions (app/learner/replay.py), through its own API."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from app.learner.inputs import Standardiser
from app.learner.replay import Replay


def filled(n: int, **settings) -> Replay:
    """A replay of ``n`` decisions: input i/n (each value), action i % 3."""
    replay = Replay(members=2, **settings)
    for i in range(n):
        replay.add([i / n] * 3, i % 3)
    return replay


def drawn_index(replay: Replay, rows: torch.Tensor) -> np.ndarray:
    """Which kept decision each drawn row is (inputs are distinct per decision)."""
    states = torch.from_numpy(replay.states().copy())
    return (rows[..., :3].reshape(-1, 1, 3) == states).all(dim=2).float().argmax(dim=1).numpy()


def test_every_decision_is_kept_with_its_action_one_hot() -> None:
    replay = filled(700)
    assert replay.decisions == 700
    assert np.array_equal(replay.actions(), np.arange(700) % 3)
    assert replay.rows(5, 6)[0].tolist() == pytest.approx([5 / 700] * 3 + [0.0, 0.0, 1.0])


def test_while_few_each_minibatch_is_every_decision_once() -> None:
    replay = filled(50, batch_size=64)
    rows = replay.minibatch(torch.Generator())
    assert rows.shape == (2, 50, 6)
    assert sorted(drawn_index(replay, rows[:1])) == list(range(50))


def test_column_0_is_the_newest_and_a_share_comes_from_the_recent_window() -> None:
    replay = filled(2000, batch_size=129, recent_share=0.5, recent_window=100)
    rows = replay.minibatch(torch.Generator().manual_seed(0))
    index = drawn_index(replay, rows).reshape(2, 129)
    assert (index[:, 0] == 1999).all()
    assert (index[:, 1:65] >= 1899).all()  # 64 recent columns
    assert index[:, 65:].min() < 1000  # the rest from all of them


def test_a_half_life_draws_recent_decisions_more_often() -> None:
    ages = {}
    for half_life in (0, 100):
        replay = filled(2000, batch_size=128, recent_share=0.0, half_life=half_life)
        generator = torch.Generator().manual_seed(1)
        index = np.concatenate([drawn_index(replay, replay.minibatch(generator)) for _ in range(40)])
        ages[half_life] = 1999 - index
    assert 800 < np.median(ages[0]) < 1200  # uniform over all of them
    assert 80 < np.median(ages[100]) < 120  # the median of an exponential: its half-life
    assert ages[100].max() < 2000


def test_prior_decisions_make_a_shrinking_share_and_none_for_only_new() -> None:
    replay = filled(400, batch_size=128)
    replay.mark_prior(300, 20.0)
    generator = torch.Generator().manual_seed(2)
    share = float((drawn_index(replay, replay.minibatch(generator)) < 300).mean())
    assert share == pytest.approx(20 / 120, abs=0.05)
    assert (drawn_index(replay, replay.minibatch(generator, only_new=True)) >= 300).all()
    replay.mark_prior(300, 0.0)  # after a detected change: as a fresh learner's while few
    assert sorted(drawn_index(replay, replay.minibatch(generator)[:1])) == list(range(300, 400))


def test_forget_drops_the_newest_matching_decision_of_this_child_only() -> None:
    replay = Replay(members=1)
    for values, action in (([0.1] * 3, 0), ([0.2] * 3, 1), ([0.1] * 3, 0), ([0.3] * 3, 2)):
        replay.add(values, action)
    replay.mark_prior(1, 20.0)
    x = torch.tensor([0.1] * 3)
    assert replay.forget(x, 0) and replay.decisions == 3
    assert replay.actions().tolist() == [0, 1, 2]
    assert not replay.forget(x, 0)  # the one left is a prior one
    assert not replay.forget(torch.tensor([0.2] * 3), 0)  # another action


def test_supersede_drops_nearby_prior_decisions_of_another_action() -> None:
    replay = Replay(members=1)
    for values, action in (([0.5] * 3, 0), ([0.9] * 3, 0), ([0.51] * 3, 2), ([0.505] * 3, 2)):
        replay.add(values, action)
    replay.mark_prior(2, 20.0)
    identity = Standardiser(enabled=False)
    assert replay.supersede(0.05, identity) == 1  # the prior one at 0.5; not the one at 0.9
    assert replay.prior == 1 and replay.decisions == 3
    assert replay.actions().tolist() == [0, 2, 2]
    assert replay.supersede(0.05, identity) == 0  # the prior one left is far from the newest


def test_a_state_dict_round_trip_keeps_the_decisions_and_the_prior_marking() -> None:
    replay = filled(300)
    replay.mark_prior(120, 5.0)
    again = Replay(members=2)
    again.load_state_dict(replay.state_dict())
    assert np.array_equal(again.rows(), replay.rows()) and (again.prior, again.strength) == (120, 5.0)
    g1, g2 = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    assert torch.equal(again.minibatch(g1), replay.minibatch(g2))


def test_ages_are_a_seventh_column_counted_from_the_newest() -> None:
    few = filled(50, batch_size=64)
    rows = few.minibatch(torch.Generator(), ages=True)
    assert rows.shape == (2, 50, 7)
    assert np.array_equal(rows[0, :, 6].numpy(), 49 - drawn_index(few, rows[:1]))
    many = filled(2000, batch_size=129)
    rows = many.minibatch(torch.Generator().manual_seed(0), ages=True)
    assert rows.shape == (2, 129, 7)
    assert np.array_equal(rows[..., 6].numpy().reshape(-1), 1999 - drawn_index(many, rows))
    without = many.minibatch(torch.Generator().manual_seed(0))
    assert torch.equal(rows[..., :6], without)  # the same draws
