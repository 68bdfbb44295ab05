"""The change detector (app/learner/change.py), through its own API: ``update`` then ``drift_detected``."""

from __future__ import annotations

from app.learner.change import ChangeDetector


def feed(detector: ChangeDetector, surprises: list[tuple[int, float]]) -> list[int]:
    """Tell the detector of surprises (clock, confidence); the clocks where it saw a change."""
    return [clock for clock, confidence in surprises if detector.update(clock, confidence)]


def test_a_run_of_surprises_after_a_settled_spell_is_a_change() -> None:
    detector = ChangeDetector(surprises=4, confident_surprises=0, window=10, gap=150, settled=0.06)
    quiet = [(t, 0.5) for t in range(10, 300, 40)]  # a few, spread out
    run = [(400, 0.5), (402, 0.5), (405, 0.5), (407, 0.5)]
    assert feed(detector, quiet + run) == [407]
    assert detector.drift_detected and detector.changes == 1 and detector.run_start == 400
    assert detector.since_change(420) == 13


def test_confident_surprises_see_it_sooner() -> None:
    sure = ChangeDetector(surprises=4, confident_surprises=2, confident=0.99)
    assert feed(sure, [(400, 0.995), (402, 0.999)]) == [402]
    unsure = ChangeDetector(surprises=4, confident_surprises=2, confident=0.99)
    assert feed(unsure, [(400, 0.5), (402, 0.6)]) == []


def test_no_change_without_a_settled_spell_nor_too_soon_after_one() -> None:
    detector = ChangeDetector(surprises=4, confident_surprises=0, gap=150, settled=0.06)
    busy = [(t, 0.5) for t in range(160, 400, 5)]  # a surprise every 5 decisions: never settled
    assert feed(detector, busy) == []
    early = ChangeDetector(surprises=4, confident_surprises=0, window=10, gap=150)
    assert feed(early, [(100, 0.5), (101, 0.5), (102, 0.5), (103, 0.5)]) == []  # within 160 of the start


def test_restart_for_a_new_child_starts_the_count_again() -> None:
    detector = ChangeDetector(confident_surprises=0)
    feed(detector, [(400, 0.5), (401, 0.5), (402, 0.5), (403, 0.5)])
    assert detector.changes == 1
    detector.restart(500, new_child=True)
    assert detector.changes == 0 and detector.since_change(510) is None


def test_zero_surprises_never_detects() -> None:
    assert feed(ChangeDetector(surprises=0), [(400 + t, 1.0) for t in range(20)]) == []


def test_a_state_dict_round_trip_detects_the_same() -> None:
    detector = ChangeDetector(confident_surprises=0)
    feed(detector, [(300, 0.5), (400, 0.5), (401, 0.5)])
    again = ChangeDetector(confident_surprises=0)
    again.load_state_dict(detector.state_dict())
    assert feed(again, [(402, 0.5), (403, 0.5)]) == feed(detector, [(402, 0.5), (403, 0.5)]) == [403]
