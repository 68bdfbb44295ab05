"""bench.fast_path: both apps answer, and the fast one by its fast path."""

from __future__ import annotations

import asyncio

from bench.fast_path import measure


def test_a_tiny_run_measures_both_paths() -> None:
    per = asyncio.run(measure(rounds=1, n=3, learner="random"))  # asserts every answer is 200
    assert set(per) == {"fast path", "FastAPI route"}
    assert all(len(v) == 1 and v[0] > 0 for v in per.values())
