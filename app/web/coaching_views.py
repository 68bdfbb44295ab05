"""Coaching on the pages: the coach-mode line under a step's outcome, and who gets it by default.

In simulation the expert is the child's own rule (``app.sessions.coaching``); every line that
shows it says that a real child has no such rule. With coach mode off nothing of the expert is
shown until the review.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.domain import Role
from app.engine import StepRecord
from app.sessions.coaching import SIMULATION_ONLY, CoachedStep, expert_action, explain, quality
from app.store import SessionInfo
from app.web.auth import Principal


def coach_default(user: Principal) -> bool:
    """Coach mode when a request does not say: on for a trainee's session, off for others
    (a researcher running a study sets it as the study needs)."""
    return user.user.role is Role.TRAINEE


@dataclass(frozen=True, slots=True)
class CoachLine:
    """What the expert would have done at a step, in words, and the caveat."""

    step: int
    text: str
    right: bool
    note: str = SIMULATION_ONLY
    expert: str = ""
    """The expert's action."""

    @property
    def announcement(self) -> str:
        """What a screen reader says after the step's outcome: short (the line itself has the why)."""
        return "Coach: right." if self.right else f"Coach: the expert would have chosen {self.expert}."


def coach_line(record: StepRecord, info: SessionInfo) -> CoachLine | None:
    """The coach-mode line for a step; ``None`` when the session's coach mode is off."""
    if not info.spec.coach:
        return None
    expert = expert_action(record.state, info.spec)
    step = CoachedStep(record, expert, quality(record, expert))
    return CoachLine(
        record.step, explain(step, info.spec), step.quality.value == "right", expert=expert.label
    )
