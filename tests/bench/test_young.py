"""``bench.young``: a young learner's CPU per decision, and its arguments."""

from __future__ import annotations

import math

import pytest

from bench.young import cost, main


def test_cost_is_a_positive_time_per_decision() -> None:
    ms = cost({"linear_decisions": 0}, steps=3, seeds=1)
    assert math.isfinite(ms) and ms > 0


def test_bad_sizes_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["--steps", "0"])
    assert stopped.value.code == 2
    assert "--steps and --seeds must be positive" in capsys.readouterr().err
