"""The coaching API's response shapes: a session's scorecard and a trainee's progress."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from app.domain import DecisionQuality
from app.sessions.coaching import EARLY_STEPS, SIMULATION_ONLY, Scorecard


class TimingOut(BaseModel):
    """Response times of one kind of decision."""

    model_config = ConfigDict(from_attributes=True)

    count: int
    median_ms: float | None
    p90_ms: float | None = Field(description="the 90th percentile")


class LeftOutOut(BaseModel):
    """Steps a count left out, for one reason (``app.sessions.attended``)."""

    model_config = ConfigDict(from_attributes=True)

    reason: str = Field(description="why: e.g. the countdown ran out while no page of the session was open")
    steps: list[int]
    words: str = Field(description='in a sentence: "3 steps left out: ran while …"')


class ScorecardOut(BaseModel):
    """``GET /api/sessions/{id}/scorecard``: the session against the expert (docs/coaching.md)."""

    model_config = ConfigDict(from_attributes=True)

    session_id: str
    steps: int
    agreement: float | None = Field(
        description="share of steps where what ran was the expert's choice; null: an observed child "
        "has no expert (then every expert figure is null and errors is empty)"
    )
    agreement_early: float | None = Field(description=f"the same over the first {EARLY_STEPS} steps")
    agreement_late: float | None = Field(description=f"the same after the first {EARLY_STEPS} steps")
    early_steps: int = EARLY_STEPS
    errors: dict[DecisionQuality, list[int]] = Field(description="the steps of each kind of error")
    accepted: TimingOut
    overridden: TimingOut
    final_performance: float | None
    expert_final_performance: float | None = Field(
        description="the child's final performance under the expert: same child, seed and steps"
    )
    robot_agreement: float | None = Field(
        description="how often the learner's final policy proposes the expert's action over the "
        "child's states (balanced over the expert's three regions)"
    )
    note: str = SIMULATION_ONLY
    left_out: list[LeftOutOut] = Field(
        default=[],
        description="steps not counted as the person's (steps and every figure but the final "
        "performances count only the others), by reason",
    )

    @classmethod
    def of(cls, session_id: str, card: Scorecard) -> ScorecardOut:
        """The response for a session's scorecard."""
        fields = {name: getattr(card, name) for name in cls.model_fields if hasattr(card, name)}
        return cls.model_validate({**fields, "session_id": session_id})
