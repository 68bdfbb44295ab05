"""bench.batched on tiny sizes: it runs and measures what it says."""

from __future__ import annotations

from bench.batched import measure


def test_batched_and_separate_updates_are_both_measured() -> None:
    separate, batched = measure(2, repeats=2)
    assert separate > 0 and batched > 0
