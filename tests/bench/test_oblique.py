"""``bench.oblique``: the oblique supervisor, a run, and its arguments."""

from __future__ import annotations

import numpy as np
import pytest

from bench.oblique import Oblique, interventions, main


def test_the_oblique_rule_is_the_scripted_one_at_no_mix_and_differs_with_one() -> None:
    from app.supervisor import ScriptedSupervisor

    rng = np.random.default_rng(0)
    states = rng.random((300, 3))
    scripted = ScriptedSupervisor()
    assert all(Oblique(0.0)(s, 0) == scripted(s, 0) for s in states)
    assert any(Oblique(0.35)(s, 0) != scripted(s, 0) for s in states)


def test_a_short_run_counts_interventions() -> None:
    steps = interventions({}, 0.35, 30, seed=1)
    assert len(steps) == 30 and 0 < sum(steps) < 30


def test_bad_arguments_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (["--seeds", "0"], ["--mix", "0.9"], ["--steps", "50"]):
        with pytest.raises(SystemExit) as stopped:
            main(argv)
        assert stopped.value.code == 2
    assert "must be" in capsys.readouterr().err
