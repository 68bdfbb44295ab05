"""bench.workload on tiny sizes: the runs, the measures and the report."""

from __future__ import annotations

import numpy as np

from bench.common import Context
from bench.workload import Task, measure, report, run_task, settle_step, summary


def test_settle_step() -> None:
    assert settle_step(np.zeros(200)) == 50  # settled from the first window
    assert settle_step(np.ones(200)) == float("inf")
    x = np.zeros(300)
    x[[10, 20, 120]] = 1  # windows up to the one starting at 120 reach 1/50 = 2% only: fine
    assert settle_step(x) == 50
    x[[121, 122]] = 1  # 3 in 50 steps = 6%: the last window holding all three starts at 120
    assert settle_step(x) == 120 + 1 + 50
    x[-1] = x[-2] = x[-3] = 1
    assert settle_step(x) == float("inf")


def test_run_task_records_every_step_and_the_autonomous_phase() -> None:
    out = run_task(Task("high", "random", seed=3, steps=80, auto_steps=30))
    assert out.intervened.shape == out.wrong.shape == (80,)
    # Supervised by the perfect rule, an intervention is exactly a proposal the rule disagrees with.
    assert np.array_equal(out.intervened, out.wrong)
    assert 0.3 < out.intervened.mean() < 0.95  # random proposals: the rule agrees about 1 time in 3
    assert out.performance.shape == (81,)
    assert set(out.auto) == {"disagreement", "perf_start", "perf_end", "scripted_end"}
    assert out.auto["perf_start"] == out.performance[-1]
    assert 0.0 <= out.auto["disagreement"] <= 1.0


def test_imperfect_supervisor_intervenes_other_than_the_rule() -> None:
    out = run_task(Task("low", "paper", seed=1, steps=200, wrong_p=0.3, miss_p=0.3))
    assert out.task.kind == "imperfect"
    assert not np.array_equal(out.intervened, out.wrong)


def test_measure_and_report(tmp_path) -> None:
    results = measure(seeds=2, steps=60, auto_steps=20, learners=("paper", "random"), jobs=1)
    kinds = {o.task.kind for o in results.outcomes}
    assert kinds == {"perfect", "imperfect", "pretrained"}
    s = summary(results)
    assert set(s["grid"]) == {(p, n) for p in ("high", "asymmetric", "low") for n in ("paper", "random")}
    assert set(s["pretrained"]) == {"paper"}  # random learns nothing: not pretrained
    for g in s["grid"].values():
        assert 0.0 <= g["last_200"] <= 1.0
        assert g["runs"] == 2
    text = report(results, Context(img_dir=tmp_path))
    assert "| high | paper |" in text
    assert "### A pretrained learner on a new child" in text
    for name in ("workload-rate", "workload-pretrained", "workload-imperfect"):
        assert (tmp_path / f"bench-{name}.png").stat().st_size > 1000
