"""The studies API's bodies and answers (``docs/api.md``, "Studies").

A study's body is the study file's values as JSON: the models below document it and refuse unknown
fields; the ranges and the names are checked once, by ``app.studies.design.from_dict`` (its
sentence is the 422's detail).
"""

from __future__ import annotations

from datetime import datetime
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, Strict, create_model

from app.domain import TLX_SCALES, WHOLE, Flag, Name, ProfileName, TlxScale
from app.studies.design import (
    MAX_CONDITIONS,
    MAX_PARTICIPANTS,
    MAX_PRACTICE_STEPS,
    MAX_PROTOCOL,
    MAX_STEPS,
    POLICY_SETTINGS,
    STUDY_LEARNERS,
)
from app.web.schemas import BLIND_NOTE, Child, SessionOut, setting


def _whole(low: int, high: int, description: str, default: Any = ...) -> Any:
    return (Annotated[int, Strict(), Field(ge=low, le=high), WHOLE], Field(default, description=description))


class ConditionValues(BaseModel):
    """What a study's condition does with its values (the fields: :data:`ConditionIn`)."""

    model_config = ConfigDict(extra="forbid")


if TYPE_CHECKING:  # the condition's session settings are made from SessionSpec's (to mypy: its base)
    ConditionIn = ConditionValues
else:
    ConditionIn = create_model(
        "ConditionIn",
        __base__=ConditionValues,
        __module__=__name__,
        __doc__="One condition: a session template every participant meets once.",
        name=(Name, ...),
        learner=(
            Literal[STUDY_LEARNERS],
            Field("sparc", description="a session's learner, or wizard (Wizard-of-Oz: nothing is proposed)"),
        ),
        child=(Child, ProfileName.HIGH),
        steps=_whole(1, MAX_STEPS, "the session ends itself after this many steps"),
        countdown_s=setting("countdown_s", note="A wizard session always waits."),
        **{name: setting(name) for name in POLICY_SETTINGS},
    )


class StudyCreate(BaseModel):
    """``POST /api/studies``: the study file's values."""

    model_config = ConfigDict(extra="forbid")

    name: Name
    # Its bound (MAX_PROTOCOL characters) is the study's own check, said in words, and not the
    # schema's: a client that counts UTF-16 code units (a surrogate pair as two) would read a
    # maxLength otherwise than the server, which counts characters.
    protocol: str = Field(
        "", description=f"the instructions shown to participants (at most {MAX_PROTOCOL:,} characters)"
    )
    participants: Annotated[int, Strict(), Field(ge=1, le=MAX_PARTICIPANTS), WHOLE] = Field(
        12, description="how many participants the study enrols"
    )
    practice_steps: Annotated[int, Strict(), Field(ge=0, le=MAX_PRACTICE_STEPS), WHOLE] = Field(
        0, description="steps of the practice session before the first condition"
    )
    debrief: Flag = Field(
        False,
        description="after the last questionnaire, show the participant which condition each session was "
        "and let them open their sessions' reviews (false: they never see either)",
    )
    conditions: list[ConditionIn] = Field(
        min_length=1, max_length=MAX_CONDITIONS, description="their names differ from each other"
    )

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


class StudyListed(BaseModel):
    """A study in the list (``GET /api/studies``)."""

    id: str
    name: str
    conditions: list[str]
    enrolled: int = Field(description="participants enrolled so far")
    participants: int = Field(description="participants the study plans")
    created_by: str | None
    created_at: datetime


class LinkOut(BaseModel):
    """A participant's new one-time link (the old one no longer works)."""

    participant: str
    link: str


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

    kept_from_participants: ClassVar[tuple[str, ...]] = (
        *SessionOut.kept_from_participants,
        "study_condition",
    )
    study_id: str
    participant: str
    study_condition: str | None = Field(description=f"the condition's name. {BLIND_NOTE}")
    position: int = Field(description="0: the practice; 1, 2, …: the participant's conditions in order")
    steps_total: int = Field(description="the session ends itself after this many steps")


class ParticipantProgressOut(BaseModel):
    """Where a participant is in a study (``GET /api/studies/{id}/participants/{code}``)."""

    participant: str
    stage: str = Field(description="start, session, questionnaire, finished or withdrawn")
    position: int
    total: int
    condition: str | None = Field(
        description="the condition of the session that runs or comes next; null at the start of the "
        "practice and at the end, and for the participant themselves while the study keeps its blind"
    )
    session_id: str | None


class ParticipantOut(ParticipantProgressOut):
    """A participant on the researcher's board (``GET /api/studies/{id}/participants``)."""

    username: str
    by_link: bool = Field(description="enrolled with a one-time link (an account made for them)")
    last_seen: datetime = Field(description="the newest of: enrolled, a session, a proposal, an answer")
    withdrawn_at: datetime | None


class QuestionnaireAnswers(BaseModel):
    """What a NASA-TLX answer does with its scales (the fields: :data:`QuestionnaireIn`)."""

    model_config = ConfigDict(extra="forbid")

    def scales(self) -> dict[str, int]:
        """The six subscales by name."""
        return {name: int(getattr(self, name)) for name in TLX_SCALES}


if TYPE_CHECKING:  # one field per subscale of TLX_SCALES (to mypy: the base)
    QuestionnaireIn = QuestionnaireAnswers
else:
    QuestionnaireIn = create_model(
        "QuestionnaireIn",
        __base__=QuestionnaireAnswers,
        __module__=__name__,
        __doc__="The raw NASA-TLX: six subscales, each a whole number from 0 to 100.",
        **{name: (TlxScale, ...) for name in TLX_SCALES},
    )


class QuestionnaireOut(BaseModel):
    session_id: str
    scales: dict[str, int]
    tlx: float = Field(description="raw TLX: the mean of the six subscales")
    submitted_at: datetime
    set_at: dict[str, datetime] | None = Field(
        description="when the participant set each scale (the form's; an API answer sets all as it is sent)"
    )
