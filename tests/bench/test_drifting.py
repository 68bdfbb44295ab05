"""``bench.drifting`` on tiny sizes: each part runs, the rule on the view is the supervisor's rule."""

from __future__ import annotations

import numpy as np
import pytest

from bench.drifting import Task, main, run_task, summary


@pytest.mark.parametrize("part", ["drift", "noise", "fixed", "own"])
def test_each_part_runs_and_counts_interventions(part: str) -> None:
    task, steps, cpu = run_task(Task(part, "sparc", "high", 0, 60, 0.2, 0.05))
    assert task.part == part and steps.shape == (60,) and steps.dtype == bool and cpu > 0
    assert 0 < steps.sum() < 60


def test_the_rule_never_intervenes_on_a_clean_child_and_does_on_a_noisy_view() -> None:
    _, clean, _ = run_task(Task("drift", "rule", "asymmetric", 1, 200, 0.2, 0.05))
    _, noisy, _ = run_task(Task("noise", "rule", "asymmetric", 1, 200, 0.2, 0.05))
    assert clean.sum() == 0 and noisy.sum() > 0


def test_the_summary_has_a_row_per_part_and_learner() -> None:
    rows = [
        (Task("own", "sparc", c, 0, 300, 0.2, 0.0), np.zeros(300, dtype=bool), 0.001) for c in ("high", "low")
    ]
    text = summary(rows)
    assert "| own | sparc | 0.0 | 0.0 | 0.00 | 0.0 / 0.0 | 1.000 |" in text


def test_unknown_parts_are_refused() -> None:
    with pytest.raises(SystemExit):
        main(["--parts", "sideways"])
