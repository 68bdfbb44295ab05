"""The review's views: the scorecard's words, the map's alt text, the replay of one step.

Everything is read off :class:`~app.sessions.coaching.SessionReview` (computed once per ended
session, :mod:`app.web.review`); the expert shown is the simulated child's own rule, and the
views say that a real child has no such rule.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.domain import Action, DecisionQuality
from app.engine import StepRecord
from app.sessions.coaching import SessionReview, explain
from app.web.coaching_views import CoachLine
from app.web.present import Outcome, Reading, outcome, readings


def percent(value: float | None) -> str:
    """A share as the scorecard prints it: 93.3 %; – when there is none."""
    return "–" if value is None else f"{100 * value:.1f} %"


def milliseconds(value: float | None) -> str:
    return "–" if value is None else f"{value:.0f} ms"


ERROR_WORDS = {
    DecisionQuality.ACCEPTED_WRONG: "accepted (or let run) a wrong proposal",
    DecisionQuality.OVERRODE_RIGHT: "overrode a right proposal",
    DecisionQuality.CHOSE_WRONG: "overrode a wrong proposal with another wrong action",
}


def map_alt(review: SessionReview) -> str:
    """The map's alt text: what it shows, the threshold lines and the marks, in words."""
    if review.info.spec.observed:
        return (
            "What you taught the robot: its final policy over engagement (across, 0 to 1) and "
            "motivation (up, 0 to 1), each region coloured by the action it proposes there; a real "
            "child has no known thresholds, so none are drawn and no decision is marked wrong."
        )
    m, e = review.info.spec.thresholds
    wrong = sum(s.quality is not DecisionQuality.RIGHT for s in review.coached)
    return (
        "What you taught the robot: its final policy over engagement (across, 0 to 1) and "
        "motivation (up, 0 to 1), each region coloured by the action it proposes there; dashed "
        f"threshold lines mark the child's motivation threshold {m:g} (across) and engagement "
        f"threshold {e:g} (up); {wrong} wrong decision{'s' if wrong != 1 else ''} of yours are "
        "marked where they were taken."
    )


@dataclass(frozen=True, slots=True)
class ReplayStep:
    """One step of a stored session as it was live, with the expert's choice beside it."""

    step: int
    last: int
    readings: list[Reading]
    proposed: str
    scores: list[tuple[str, str]]
    confidence: int
    window: str
    outcome: Outcome
    response: str
    expert: str | None
    """The expert's choice (``None``: an observed child, who has no expert)."""
    coach: CoachLine | None
    quality: str
    """The decision against the expert (``""``: no expert to judge it by)."""
    robot_after: str
    previous_mistake: int | None
    next_mistake: int | None

    @property
    def said(self) -> str:
        """What a screen reader hears when the scrubber moves here."""
        coached = "" if self.coach is None else f" {self.coach.text}"
        return f"Step {self.step} of {self.last}. {self.outcome.verdict}{coached}"


def _window(record: StepRecord) -> str:
    if record.window_s is None:
        return "it waited for a decision" if record.proposal_id else "no countdown (a batch run)"
    return f"a {record.window_s:g} s window"


def _robot_after(review: SessionReview, index: int) -> str:
    if index + 1 < len(review.records):
        after = review.records[index + 1]
        return (
            f"after learning from this step the robot proposed {after.proposed_action.label} at step "
            f"{after.step}, {round(100 * after.confidence)} % sure"
        )
    return "the session ended after this step"


def replay_step(review: SessionReview, index: int) -> ReplayStep:
    """The replay's view of step ``index`` (in range: the route checks)."""
    info = review.info
    coached = review.coached[index] if review.coached else None  # an observed child: no expert
    record = review.records[index] if coached is None else coached.record
    errors = [s.step for s in review.coached if s.quality is not DecisionQuality.RIGHT]
    rt = record.response_time_ms
    return ReplayStep(
        step=record.step,
        last=len(review.records) - 1,
        readings=readings(record.state, info),
        proposed=record.proposed_action.label,
        scores=[(a.label, f"{v:+.2f}") for a, v in zip(Action, record.scores, strict=True)],
        confidence=round(100 * record.confidence),
        window=_window(record),
        outcome=outcome(record, info),
        response="no response" if rt is None else f"{rt:.0f} ms",
        expert=None if coached is None else coached.expert_action.label,
        coach=None
        if coached is None
        else CoachLine(record.step, explain(coached, info.spec), coached.quality is DecisionQuality.RIGHT),
        quality="" if coached is None else coached.quality.value,
        robot_after=_robot_after(review, index),
        previous_mistake=max((s for s in errors if s < record.step), default=None),
        next_mistake=min((s for s in errors if s > record.step), default=None),
    )
