"""The random baseline: uniform proposals, nothing learnt."""

from __future__ import annotations

from collections import Counter

from app.learner import make_learner
from tests.learner.conftest import accuracy, proposals, round_trip, stream, train


def test_it_stays_near_chance_on_a_labelled_set(labelled_set) -> None:
    states, labels = labelled_set
    learner = make_learner("random", seed=0)
    train(learner, states, labels, passes=5)
    assert 0.2 <= accuracy(learner, states, labels) <= 0.47


def test_proposals_are_uniform_with_one_hot_scores() -> None:
    made = proposals(make_learner("random", seed=0), stream(3000))
    counts = Counter(p.action for p in made)
    assert all(900 <= counts[a] <= 1100 for a in range(3))
    for p in made[:50]:
        assert p.scores[p.action] == 1.0 and sorted(p.scores) == [-1.0, -1.0, 1.0]
        assert p.confidence == 1 / 3


def test_seeded_and_restored_exactly() -> None:
    pairs = stream(100)
    first, again = make_learner("random", seed=4), make_learner("random", seed=4)
    assert proposals(first, pairs) == proposals(again, pairs)
    original = make_learner("random", seed=4)
    proposals(original, pairs[:50])
    restored = make_learner("random", seed=0)
    restored.load_state_dict(round_trip(original))
    assert proposals(restored, pairs[50:]) == proposals(original, pairs[50:])
