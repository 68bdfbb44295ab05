"""Whose step is it: a countdown that ran out with no page watching is not the person's; the
scorecard and the progress count only the person's steps and say what they left out."""

from __future__ import annotations

from dataclasses import replace

from app.domain import DecisionKind, SessionSpec, StepInput
from app.engine import StepRecord, run
from app.learner import make_learner
from app.sessions.attended import UNWATCHED, counts_as_persons, left_out_reason, persons_steps
from app.sessions.coaching import scorecard
from app.sim import ChildEnv
from app.supervisor import ScriptedSupervisor


def steps(n: int) -> list[StepRecord]:
    spec = SessionSpec(name="t", profile="high", learner="random", seed=5)
    return run(ChildEnv(), make_learner("random", seed=5), ScriptedSupervisor(*spec.thresholds), n, seed=5)


def test_only_a_countdown_that_ran_out_unwatched_is_left_out() -> None:
    base = steps(1)[0]
    cases = {
        (StepInput.TIMER, False): UNWATCHED,
        (StepInput.TIMER, True): None,
        (StepInput.TIMER, None): None,  # a script followed it, no page involved
        (StepInput.KEY, True): None,
        (StepInput.API, False): None,  # a script decided it while the page was hidden
        (None, None): None,  # an old step: it counts, as it did
    }
    for (how, watched), reason in cases.items():
        record = replace(base, input=how, watched=watched)
        assert left_out_reason(record) == reason and counts_as_persons(record) is (reason is None)


def test_the_scorecard_counts_the_persons_steps_and_says_what_it_left_out() -> None:
    spec = SessionSpec(name="t", profile="high", learner="random", seed=5)
    log = steps(10)
    unwatched = {2, 3, 7}
    marked = [
        replace(r, input=StepInput.TIMER, watched=False, decision=DecisionKind.TIMED_OUT)
        if r.step in unwatched
        else replace(r, input=StepInput.KEY, watched=True)
        for r in log
    ]
    card = scorecard(marked, spec)
    assert card.steps == 7
    (left_out,) = card.left_out
    assert left_out.steps == (2, 3, 7) and left_out.words == f"3 steps left out: {UNWATCHED}"
    assert all(s not in unwatched for errors in card.errors.values() for s in errors)
    full = scorecard(log, spec)
    assert full.steps == 10 and full.left_out == ()
    kept, out = persons_steps(marked)
    assert [r.step for r in kept] == [0, 1, 4, 5, 6, 8, 9] and out == card.left_out
