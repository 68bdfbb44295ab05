"""The studies API's bodies and answers (``docs/api.md``, "Studies").

A study's body is the study file's values as JSON: the models below document it and refuse unknown
fields; the ranges and the names are checked once, by ``app.studies.design.from_dict`` (its
sentence is the 422's detail).
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, Strict

from app.domain import NAME_MAX, CountdownPolicy
from app.web.schemas import SessionOut

Scale = Annotated[int, Strict(), Field(ge=0, le=100)]


class ChildIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    motivation_threshold: float
    engagement_threshold: float


class ConditionIn(BaseModel):
    """One condition: a session template every participant meets once."""

    model_config = ConfigDict(extra="forbid")

    name: Annotated[str, Field(min_length=1, max_length=NAME_MAX)]
    learner: str = Field("sparc", description="sparc, paper, random or wizard (nothing proposed)")
    child: str | ChildIn = Field("high", description="high, asymmetric, low, or two thresholds")
    steps: int = Field(description="the session ends itself after this many steps")
    countdown_s: float | None = Field(3.0, description="null: wait for a decision (wizard always waits)")
    countdown_policy: CountdownPolicy | None = None
    countdown_min_s: float | None = None
    countdown_max_s: float | None = None
    confirm_below: float | None = None


class StudyCreate(BaseModel):
    """``POST /api/studies``: the study file's values."""

    model_config = ConfigDict(extra="forbid")

    name: Annotated[str, Field(min_length=1, max_length=NAME_MAX)]
    protocol: str = Field("", description="the instructions shown to participants")
    participants: int = Field(12, description="how many participants the study enrols")
    practice_steps: int = Field(0, description="steps of the practice session before the first condition")
    conditions: list[ConditionIn]

    def values(self) -> dict[str, Any]:
        """The study file's values (what was given, unset settings left out)."""
        return self.model_dump(mode="json", exclude_unset=True)


class StudyOut(BaseModel):
    id: str
    name: str
    protocol: str
    participants: int
    practice_steps: int
    conditions: list[dict[str, Any]]
    orders: list[list[str]] = Field(description="the balanced Latin square's rows: participant k takes row k")
    created_by: str | None
    created_at: datetime


class EnrolIn(BaseModel):
    """``POST /api/studies/{id}/participants``: ``{}`` for a one-time link, or an existing account."""

    model_config = ConfigDict(extra="forbid")

    username: str | None = Field(None, description="an existing account takes part (else a one-time link)")


class EnrolmentOut(BaseModel):
    code: str
    link: str = Field(description="where the participant starts (a one-time link works once)")
    order: list[str]
    username: str


class StudySessionOut(SessionOut):
    """A study session: the session, and where it is in the study."""

    study_id: str
    participant: str
    study_condition: str
    position: int = Field(description="0: the practice; 1, 2, …: the participant's conditions in order")
    steps_total: int = Field(description="the session ends itself after this many steps")


class ParticipantProgressOut(BaseModel):
    """Where a participant is in a study (``GET /api/studies/{id}/participants/{code}``)."""

    participant: str
    stage: str = Field(description="start, session, questionnaire or finished")
    position: int
    total: int
    condition: str | None
    session_id: str | None


class QuestionnaireIn(BaseModel):
    """The raw NASA-TLX: six subscales, 0–100 each (whole numbers)."""

    model_config = ConfigDict(extra="forbid")

    mental: Scale
    physical: Scale
    temporal: Scale
    performance: Scale
    effort: Scale
    frustration: Scale


class QuestionnaireOut(BaseModel):
    session_id: str
    scales: dict[str, int]
    tlx: float = Field(description="raw TLX: the mean of the six subscales")
    submitted_at: datetime
