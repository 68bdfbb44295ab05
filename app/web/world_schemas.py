"""The JSON shapes of a real session's world: observations, the robot's answer, the action out,
the people a session is given to (``docs/robots.md``, ``docs/api.md``)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, Strict

from app.domain import NOT_BLANK, REASON_MAX, ObservedBy, RobotKind, RobotStatus, Share, StateSource
from app.web.schemas import ActionName, Out, State, UTCTime

#: The longest name of who coded an observation (a username, or a sensor's own name).
CODER_MAX = 64
Username = Annotated[str, Field(min_length=1, max_length=CODER_MAX, pattern=NOT_BLANK)]


class ObservationIn(BaseModel):
    """``POST /api/sessions/{id}/observations``: the child as a sensor or a person sees them now."""

    model_config = ConfigDict(extra="forbid")

    performance: Share
    engagement: Share
    motivation: Share
    coder: Username | None = Field(default=None, description="who or what coded it; null: the caller")


class ObservationOut(Out):
    """One observation, as stored."""

    at: UTCTime
    state: State
    source: ObservedBy
    coder: str | None


class RobotAnswerIn(BaseModel):
    """``POST /api/sessions/{id}/done``: the operator (or a robot without MQTT) answers an action."""

    model_config = ConfigDict(extra="forbid")

    step: Annotated[int, Strict(), Field(ge=0)]
    status: Literal[RobotStatus.DONE, RobotStatus.FAILED]
    detail: Annotated[str, Field(max_length=REASON_MAX)] | None = None


class PerformingOut(Out):
    """The last step's action, out in the world: the next proposal waits for it."""

    step: int
    proposal_id: str
    action: ActionName
    sent_at: UTCTime
    delivered: bool = Field(description="the robot has it (the broker acknowledged it)")
    answer_by: UTCTime | None = Field(description="with no answer by then the session pauses")
    done_at: UTCTime | None
    robot_status: RobotStatus | None
    settle_by: UTCTime | None = Field(
        description="observed child, action done: with no fresh observation by then, the latest one "
        "is the state after"
    )


class WorldOut(BaseModel):
    """``GET /api/sessions/{id}/world``: where the state comes from and where the action goes, now."""

    source: StateSource
    robot: RobotKind
    performing: PerformingOut | None
    latest_observation: ObservationOut | None
    observers: list[str]


class ObserversIn(BaseModel):
    """``PUT /api/sessions/{id}/observers``: who may code the session's child (replaces the list)."""

    model_config = ConfigDict(extra="forbid")

    observers: Annotated[list[Username], Field(max_length=20)]


class PerformingEventOut(BaseModel):
    """A ``performing`` event: the last step's action went out (or was sent again, or answered)."""

    seq: int
    performing: PerformingOut


class ObservationEventOut(BaseModel):
    """An ``observation`` event: an observed child was coded."""

    seq: int
    observation: ObservationOut
