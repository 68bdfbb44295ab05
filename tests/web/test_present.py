"""What the pages say: values against thresholds, changes, why a step went badly, messages."""

from __future__ import annotations

import random
from dataclasses import replace
from datetime import UTC, datetime, timedelta
from decimal import Decimal

import numpy as np
import pytest
from pydantic import ValidationError

from app.domain import Action, DecisionKind, LearnerName, ProfileName, SessionSpec, Status
from app.engine import StepRecord
from app.live.session import PendingProposal
from app.store import SessionInfo
from app.web.messages import decided_elsewhere, export_filename, form_problems, spec_problems
from app.web.pages import form_body
from app.web.present import LEARNERS, header, outcome, proposal, readings, shown, side, signed, why

AT = datetime(2027, 1, 15, 8, 30, tzinfo=UTC)


def info(profile: str = "high", **spec: object) -> SessionInfo:
    s = SessionSpec(name=str(spec.pop("name", "Trainee 3, first try")), profile=ProfileName(profile), **spec)  # type: ignore[arg-type]
    return SessionInfo("s1", s, Status.RUNNING, AT, None, 12, 4)


def step(state: tuple[float, float, float], after: tuple[float, float, float], **kw: object) -> StepRecord:
    base = StepRecord(
        step=7,
        state=state,
        proposed_action=Action.PROPOSITION,
        scores=(-0.9, -0.8, 0.7),
        confidence=0.8,
        decision=DecisionKind.ACCEPTED,
        supervisor_action=None,
        executed_action=Action.PROPOSITION,
        intervened=False,
        state_after=after,
    )
    return replace(base, **kw)  # type: ignore[arg-type]


def test_the_reported_case_reads_below_the_threshold() -> None:
    # engagement 0.5989 showed as "0.60" against a 0.6 threshold it was below
    assert shown(0.5989, 0.6) == "0.59" and side(0.5989, 0.6) == "below"
    assert f"{0.5989:.2f}" == "0.60"  # what plain rounding says, and why it misled
    e = readings((0.3, 0.5989, 0.7), info())[1]
    assert e.words == "engagement 0.59, below 0.6"


def test_a_value_at_the_threshold_reads_at_or_above() -> None:
    at = float(np.float32(0.6))  # the child's state is float32: 0.6000000238…
    assert shown(at, 0.6) == "0.60" and side(at, 0.6) == "at or above"
    assert shown(0.6, 0.6) == "0.60" and side(0.6, 0.6) == "at or above"


@pytest.mark.parametrize("threshold", [0.6, 0.9, 0.35, 0.655, 0.1234, 0.0, 1.0])
def test_shown_digits_never_cross_the_threshold(threshold: float) -> None:
    rng = random.Random(7)
    near = [threshold + d for d in (-1e-3, -1e-4, -1e-6, 0.0, 1e-6, 1e-4, 4.9e-3, -4.9e-3)]
    values = [v for v in near + [rng.random() for _ in range(2000)] if 0.0 <= v <= 1.0]
    values += [float(np.float32(v)) for v in values]
    for v in values:
        text = shown(v, threshold)
        assert (Decimal(text) >= Decimal(repr(threshold))) == (v >= threshold), (v, threshold, text)


def test_values_without_a_threshold_are_plainly_rounded() -> None:
    assert shown(0.5989) == "0.60" and shown(0.304) == "0.30"


def test_a_small_change_never_reads_as_zero() -> None:
    assert signed(-0.0031) == "−0.003"
    assert signed(0.12) == "+0.12"
    assert signed(0.00004) == "no change"
    assert signed(-0.00031) == "−0.0003"


def test_a_bad_proposition_says_why_in_words() -> None:
    s = step((0.40, 0.5989, 0.72), (0.396, 0.55, 0.67))
    text = why(s, info())
    assert text is not None
    assert "engagement was 0.59, below 0.6" in text and "motivation" in text
    assert "performance fell (−0.004)" in text and text.endswith("Waving first would have helped.")
    card = outcome(s, info())
    assert card.bad and card.changes[0].text == "−0.004" and card.changes[0].direction == "down"
    assert card.announcement == "Step 7: accepted proposition. Performance −0.004. It went badly."
    assert len(card.announcement) < len(text)  # what a screen reader hears is short; the card has the why


def test_every_learner_is_described() -> None:
    assert set(LEARNERS) == set(LearnerName.values()) and all(LEARNERS.values())


def test_a_good_step_has_no_reason_to_give() -> None:
    good = step((0.40, 0.65, 0.72), (0.406, 0.60, 0.67))
    assert why(good, info()) is None and not outcome(good, info()).bad
    waving = step((0.40, 0.5, 0.72), (0.40, 0.57, 0.67), executed_action=Action.WAVING)
    assert why(waving, info()) is None
    assert outcome(waving, info()).changes[0].text == "no change"


def test_verdicts_name_what_ran() -> None:
    s = step((0.4, 0.7, 0.7), (0.41, 0.65, 0.65))
    assert outcome(s, info()).verdict == "Accepted: proposition ran."
    o = replace(s, decision=DecisionKind.OVERRIDDEN, executed_action=Action.WAVING, intervened=True)
    assert outcome(o, info()).verdict == "You chose waving instead of proposition."
    t = replace(s, decision=DecisionKind.TIMED_OUT)
    assert outcome(t, info()).verdict == "No response in time: the proposed proposition ran."


def test_a_proposal_says_its_window_or_that_it_waits() -> None:
    p = PendingProposal(
        "s1:3",
        3,
        (0.3, 0.6, 0.5),
        Action.WAVING,
        (-0.5, 0.88, -1.2),
        0.914,
        AT,
        AT + timedelta(seconds=3),
        3.0,
    )
    card = proposal(p)
    assert card.announcement == "Proposes waving, 91 percent sure. 3 seconds."
    assert [s.text for s in card.scores] == ["−0.50", "+0.88", "−1.20"]
    assert [s.percent for s in card.scores] == [25.0, 94.0, 0.0] and card.scores[1].best
    waiting = proposal(replace(p, deadline=None, window_s=None))
    assert waiting.waits and waiting.announcement.endswith("It waits for you.")


def test_the_header_explains_the_learner_and_the_countdown() -> None:
    h = header(info("asymmetric", learner="random", countdown_s=None))
    assert (h.motivation_threshold, h.engagement_threshold) == ("0.9", "0.6")
    assert "at random" in h.learner_words and h.countdown == "none (waits for you)"


def test_a_custom_threshold_out_of_range_is_said_for_the_trainee() -> None:
    form = {"profile": "custom", "motivation_threshold": "1.5", "engagement_threshold": "0.5"}
    with pytest.raises(ValidationError) as caught:
        form_body(form)
    problems = form_problems(caught.value)
    assert problems == {
        "motivation_threshold": "Motivation threshold must be a number from 0 to 1; “1.5” is not."
    }


def test_form_problems_name_each_field() -> None:
    form = {"profile": "custom", "motivation_threshold": "", "engagement_threshold": "0.5", "seed": "x"}
    with pytest.raises(ValidationError) as caught:
        form_body({**form, "countdown_s": "100"})
    problems = form_problems(caught.value)
    assert problems["motivation_threshold"].startswith("Motivation threshold is missing")
    assert (
        problems["seed"] == "Seed must be a whole number, 0 or more (or empty for a random one); “x” is not."
    )
    assert problems["countdown_s"].startswith("Countdown must be a number of seconds from 0.5 to 60")
    assert all("literal" not in m and "Input should" not in m for m in problems.values())


def test_refusals_from_below_land_on_their_field() -> None:
    missing = spec_problems("cannot read the model '/tmp/nope.pt': No such file or directory")
    assert missing == {
        "pretrained": "Pretrained model: cannot read the model '/tmp/nope.pt': No such file or directory."
    }
    assert spec_problems("seed must be an integer in [0, 2^63), got -1") == {
        "seed": "Seed must be a whole number, 0 or more (or empty for a random one)."
    }


def test_a_decision_taken_elsewhere_is_said_as_such() -> None:
    s = step((0.4, 0.7, 0.7), (0.41, 0.65, 0.65), executed_action=Action.WAVING)
    assert decided_elsewhere(s) == "Another window decided this step first: accepted waving."
    o = replace(s, decision=DecisionKind.OVERRIDDEN)
    assert decided_elsewhere(o) == "Another window decided this step first: overridden with waving."
    t = replace(s, decision=DecisionKind.TIMED_OUT)
    assert decided_elsewhere(t) == "Too late: the time ran out and the robot's proposal, waving, ran."


def test_export_files_are_named_after_the_session_and_its_date() -> None:
    assert export_filename(info(), "csv") == "trainee-3-first-try-2027-01-15.csv"
    assert export_filename(info(name="Zoë & Ada"), "parquet") == "zoe-ada-2027-01-15.parquet"
    assert export_filename(info(name="✓✓"), "jsonl") == "session-2027-01-15.jsonl"


def test_the_form_is_read_as_the_api_body_says() -> None:
    form = {"name": "  Morning  ", "profile": "low", "seed": "7", "countdown_s": "2.5", "csrf": "x"}
    spec = form_body(form).spec(3.0)
    assert (spec.name, spec.profile.value, spec.seed, spec.countdown_s) == ("Morning", "low", 7, 2.5)
    assert spec.supervisor_kind.value == "person" and spec.coach is False
    # Who decides is the form's own say; any other field of the body is an input of its name.
    more = {**form, "supervisor_kind": "script", "countdown_policy": "scaled", "confirm_below": "0.4"}
    spec = form_body(more).spec(3.0)
    assert spec.supervisor_kind.value == "person"
    assert (spec.countdown_policy.value, spec.confirm_below) == ("scaled", 0.4)
    assert form_body({**form, "no_countdown": "on"}).spec(3.0).countdown_s is None
    assert form_body({"countdown_s": ""}).spec(4.0).countdown_s == 4.0  # blank: the server's
    assert form_body({"coach_shown": "1", "coach": "on"}).spec(None).coach is True
    assert form_body({"coach_shown": "1"}).spec(None, default_coach=True).coach is False
    custom = form_body({"profile": "custom", "motivation_threshold": "0.3", "engagement_threshold": "0.8"})
    assert custom.spec(None).thresholds == (0.3, 0.8)
    with pytest.raises(ValidationError):
        form_body({**form, "seed": "7.5"})  # a whole number, as the API's
