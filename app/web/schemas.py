"""The JSON API's bodies: the contract scripted supervisors rely on.

Requests are validated strictly. Responses are read straight off the objects the layers below
hand out (``from_attributes``): a :class:`~app.store.SessionInfo`, the engine's
:class:`~app.engine.StepRecord`, the live layer's pending proposal and outcome. The types below say
how those look on the wire (actions by name, states and scores keyed by name, times in UTC), so no
route converts anything by hand.
"""

from __future__ import annotations

from dataclasses import MISSING, fields
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal, Self, get_type_hints

from fastapi import Query
from pydantic import (
    AliasPath,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainSerializer,
    PlainValidator,
    Strict,
    TypeAdapter,
    WithJsonSchema,
    create_model,
)

from app.domain import (
    ACTION_NAMES,
    STATE_NAMES,
    Action,
    Condition,
    DecisionKind,
    Flag,
    NoticeKind,
    ObservedBy,
    PaperChild,
    ProfileName,
    Reason,
    RobotStatus,
    SessionSpec,
    Share,
    StateSource,
    Status,
    StepInput,
    SupervisorKind,
    WaitReason,
    WarningReason,
)
from app.sessions.model_files import MODEL_NAME
from app.sessions.spec import REQUEST_SETTINGS, new_spec


def _keyed(names: tuple[str, ...]) -> Any:
    def to_dict(value: Any) -> Any:
        if isinstance(value, tuple | list):
            return dict(zip(names, value, strict=True))
        return value

    return to_dict


def _utc(value: Any) -> Any:
    if isinstance(value, int | float) and not isinstance(value, bool):
        return datetime.fromtimestamp(value, UTC)
    if isinstance(value, datetime) and value.tzinfo is None:
        return value.replace(tzinfo=UTC)
    return value


def _action(value: Any) -> Action:
    # On the wire an action is its name; an index is not accepted (the API speaks names).
    if isinstance(value, Action) or (isinstance(value, str) and not isinstance(value, bool)):
        return Action.parse(value)
    raise ValueError(f"an action is one of {', '.join(ACTION_NAMES)}, got {value!r}")


ActionName = Annotated[
    Action,
    PlainValidator(_action),
    PlainSerializer(lambda a: a.label, return_type=str),
    WithJsonSchema({"type": "string", "enum": list(ACTION_NAMES)}),
]
"""An action on the wire: its name (``"waving"``); in Python, :class:`~app.domain.Action`."""
PerAction = Annotated[dict[str, float], BeforeValidator(_keyed(ACTION_NAMES))]
CountPerAction = Annotated[dict[str, int], BeforeValidator(_keyed(ACTION_NAMES))]
UTCTime = Annotated[datetime, BeforeValidator(_utc)]
ModelName = Annotated[
    str, Field(pattern=f"^{MODEL_NAME.pattern}$", description="a model's name (GET /api/models)")
]


class Out(BaseModel):
    """A response, read off the attributes of what the layers below hand out."""

    model_config = ConfigDict(from_attributes=True)


class StateOut(Out):
    performance: float
    engagement: float
    motivation: float


State = Annotated[StateOut, BeforeValidator(_keyed(STATE_NAMES))]


# -- a session's settings, as SessionSpec declares them ----------------------------------------

#: The settings the API takes and shows one by one; the child's three are one object (``child``),
#: the name is the session's own (a request may leave it out), and the learner's config is set by
#: the code, not by a request.
SETTINGS = tuple(name for name in REQUEST_SETTINGS if name not in ("child", "name", "learner_config"))
_HINTS = get_type_hints(SessionSpec, include_extras=True)
_DEFAULTS = {f.name: f for f in fields(SessionSpec)}
_DESCRIPTIONS = {
    name: prop.get("description", "")
    for name, prop in TypeAdapter(SessionSpec).json_schema()["properties"].items()
}


def setting(name: str, *, kind: Any = None, default: Any = MISSING, note: str = "", **field: Any) -> Any:
    """SessionSpec's field ``name`` as a pydantic field definition: its type (with its bound),
    default and description as the spec declares them. ``kind`` replaces the type (``T | None``
    for a request that may say null), ``default`` the default; ``note`` is added to the description;
    ``field`` is more of pydantic's ``Field`` (an alias)."""
    declared = _DEFAULTS[name]
    if default is not MISSING:
        field["default"] = default
    elif declared.default_factory is not MISSING:
        field["default_factory"] = declared.default_factory
    elif declared.default is not MISSING:
        field["default"] = declared.default
    description = " ".join(part for part in (_DESCRIPTIONS[name], note) if part)
    return (_HINTS[name] if kind is None else kind, Field(description=description, **field))


# -- requests ---------------------------------------------------------------------------------


class ChildThresholds(BaseModel):
    """A custom child: the thresholds a proposition needs to be a good classification."""

    model_config = ConfigDict(extra="forbid")

    motivation_threshold: Share
    engagement_threshold: Share


Child = Annotated[
    PaperChild | ChildThresholds,
    Field(description="One of the paper's children, or a custom child's thresholds."),
]
"""A new session's child: ``"high"``, ``"asymmetric"``, ``"low"``, or custom thresholds."""


class SessionRequest(BaseModel):
    """What ``POST /api/sessions`` does with its body (the fields: :data:`SessionCreate`)."""

    model_config = ConfigDict(extra="forbid")

    def spec(self, default_countdown_s: float | None, default_coach: bool = False) -> SessionSpec:
        """The new session's validated settings, with the defaults filled in."""
        values = self.model_dump()
        if "countdown_s" not in self.model_fields_set:
            del values["countdown_s"]  # omitted: the server's; null: no countdown
        if values.get("coach") is None:  # a real child has no expert to coach with
            values["coach"] = default_coach and values.get("source") != StateSource.OBSERVED
        return new_spec(default_countdown_s=default_countdown_s, **values)


_REQUEST = {
    "name": setting(
        "name", kind=_HINTS["name"] | None, default=None, note="Null or omitted: the child and the time."
    ),
    "child": (Child, ProfileName.HIGH),
    **{name: setting(name) for name in SETTINGS},
}
_REQUEST.update(
    seed=setting("seed", kind=_HINTS["seed"] | None, default=None, note="Null or omitted: drawn at random."),
    countdown_s=setting("countdown_s", default=None, note="Omitted: the server's (``SPARC_COUNTDOWN_S``)."),
    supervisor_kind=setting("supervisor_kind", default=SupervisorKind.API),
    pretrained=setting(
        "pretrained", kind=ModelName | None, note="A request names a model of the models folder."
    ),
    coach=setting("coach", kind=Flag | None, default=None, note="Null: on for a trainee, else off."),
    condition=setting("condition", kind=Literal[Condition.SUPERVISED, Condition.WIZARD]),
)


class DecisionIn(BaseModel):
    """``POST /api/sessions/{id}/decisions``: ``action`` null or the proposed one accepts."""

    model_config = ConfigDict(extra="forbid")

    proposal_id: Annotated[str, Field(min_length=1, max_length=200)]
    action: ActionName | None = None
    response_time_ms: Annotated[float, Strict(), Field(ge=0, le=3_600_000, allow_inf_nan=False)] | None = None


class ExclusionIn(BaseModel):
    """``POST /api/sessions/{id}/steps/{step}/exclude``: why the learner should forget the step."""

    model_config = ConfigDict(extra="forbid")

    reason: Reason = Field(description="kept without the spaces around it")


# -- responses --------------------------------------------------------------------------------


class ChildOut(Out):
    """The session's child: a paper child or ``custom``, and the thresholds a proposition needs."""

    profile: ProfileName
    motivation_threshold: Share
    engagement_threshold: Share


class NoticeOut(Out):
    kind: NoticeKind
    step: int = Field(description="the step at which the notice came")
    message: str


class AttentionOut(Out):
    """The attention guard's rolling figures (``docs/supervision.md``)."""

    proposals: int = Field(description="decided proposals in the rolling window")
    refusal_rate: float
    good_refused: int | None = Field(
        description="overrides of a proposal the child's rule says was right; null: an observed "
        "child (no rule is known)"
    )
    rubber_stamps: int = Field(description="accepts faster than guard.rubber_stamp_ms")
    rubber_stamp_streak: int
    consecutive_timeouts: int
    asking: bool = Field(description="proposals require confirmation: the refusal rate is high")
    notices: list[NoticeOut]


class WarningOut(Out):
    """An earlier step in a similar state where the proposed action went badly."""

    step: int
    session_id: str
    reason: WarningReason
    distance: float = Field(description="in the learner's standardised input space")


#: What a study's participant is not told about a session while the study keeps its blind
#: (``docs/studies.md``): which learner proposes and how it started, the session's condition, and
#: how the child changes — with the child's thresholds (:class:`SessionFacts`' ``child``), the
#: expert's answer key. In their view each of these is null.
BLINDED = ("learner", "pretrained", "condition", "change_at", "change_to", "drift", "drift_steps")
BLIND_NOTE = "Null: kept from a study's participant while the study keeps its blind."
HIDDEN_NOTE = (
    "Null in a Wizard-of-Oz session as its study participant sees it: the learner that watches "
    "is hidden from them (nothing is proposed)."
)


class SessionFacts(Out):
    """A session's status and counters (with its settings: :data:`SessionOut`)."""

    #: What :meth:`blinded` empties: :data:`BLINDED` and the child.
    kept_from_participants: ClassVar[tuple[str, ...]] = (*BLINDED, "child")

    id: str
    name: str
    status: Status
    step: int = Field(validation_alias="step_count", description="steps executed")
    child: ChildOut | None = Field(validation_alias="spec", description=BLIND_NOTE)
    interventions: int
    intervention_rate: float
    created_at: UTCTime
    ended_at: UTCTime | None
    pending_proposal_id: str | None
    owner: str | None = Field(default=None, description="who created the session (null: a batch run)")
    observers: list[str] = Field(default=[], description="who the session was given to, to code its child")
    attention: AttentionOut | None = Field(description="null unless the session is live")

    def blinded(self) -> Self:
        """The session as a study's participant sees it while the study keeps its blind."""
        return self.model_copy(update=dict.fromkeys(self.kept_from_participants))


# The request's and the session's fields are made from SessionSpec's when this module is loaded;
# to mypy, each is the base class that says what it does with them.
if TYPE_CHECKING:
    SessionCreate = SessionRequest
    SessionOut = SessionFacts
else:
    SessionCreate = create_model(
        "SessionCreate",
        __base__=SessionRequest,
        __module__=__name__,
        __doc__="``POST /api/sessions``: a new session's settings; an omitted one takes its default.",
        **_REQUEST,
    )
    SessionOut = create_model(
        "SessionOut",
        __base__=SessionFacts,
        __module__=__name__,
        __doc__="A session: its settings, status and counters.",
        **{
            name: setting(name, validation_alias=AliasPath("spec", name))
            if name not in BLINDED
            else setting(
                name, kind=_HINTS[name] | None, note=BLIND_NOTE, validation_alias=AliasPath("spec", name)
            )
            for name in SETTINGS
        },
    )


class ProposalOut(Out):
    """The pending proposal; ``deadline`` is absolute (null: no countdown, wait for a decision)."""

    proposal_id: str
    step: int
    state: State
    action: ActionName | None = Field(description="null in a wizard session: nothing is proposed")
    scores: PerAction | None = Field(description=f"the learner's scores. {HIDDEN_NOTE}")
    confidence: float | None = Field(description=f"the learner's confidence. {HIDDEN_NOTE}")
    deadline: UTCTime | None
    proposed_at: UTCTime
    shown_at: UTCTime | None = Field(
        default=None,
        description="when a page first drew it (its countdown restarted then); null: not reported",
    )
    countdown_s: float | None = Field(description="the same as window_s (kept for older clients)")
    window_s: float | None = Field(description="the window it was given; null: it waits for a decision")
    requires_confirmation: bool
    waits_because: WaitReason | None = Field(
        description="why it waits: no_countdown, unsure (confidence below confirm_below), asking (the "
        "attention guard); null when it has a window"
    )
    warnings: list[WarningOut]

    def blinded(self) -> Self:
        """The proposal as a study's participant sees it: nothing of a hidden learner."""
        if self.action is not None:
            return self
        return self.model_copy(update={"scores": None, "confidence": None})


class StepOut(Out):
    """One executed step, with the cumulative counts the charts draw."""

    step: int
    proposal_id: str | None = Field(description="null for steps stored by batch runs")
    state: State
    proposed_action: ActionName | None = Field(description=f"what the learner proposed. {HIDDEN_NOTE}")
    scores: PerAction | None = Field(description=f"the learner's scores. {HIDDEN_NOTE}")
    confidence: float | None = Field(description=f"the learner's confidence. {HIDDEN_NOTE}")
    decision: DecisionKind
    executed_action: ActionName
    intervened: bool
    state_after: State
    decided_at: UTCTime | None
    decided_by: str | None = Field(default=None, description="who decided; null: a time-out or a batch run")
    response_time_ms: float | None
    interventions: int = Field(description="interventions of the session up to and including this step")
    proposed_counts: CountPerAction | None = Field(
        description=f"proposals per action up to and including this step. {HIDDEN_NOTE}"
    )
    window_s: float | None = Field(description="the window the proposal was given; null: none")
    requires_confirmation: bool
    excluded: bool = Field(description="the supervisor took back what the learner learnt from it")
    exclusion_reason: str | None
    excluded_at: UTCTime | None
    input: StepInput | None = Field(
        default=None,
        description="how the decision reached the server: key or pointer (the live page), api, or "
        "timer (the countdown ran out); null: a batch run or a step stored before it was kept",
    )
    watched: bool | None = Field(
        default=None,
        description="a page of the session was open and visible when the step was decided; null: no "
        "page of the session had been open (an API-driven session), a batch run, or an older step",
    )
    state_source: ObservedBy | None = Field(
        default=None,
        description="who or what gave the state: simulated (the simulated child), observer (a person on "
        "the observer page), api or mqtt (a sensor); null: a batch run or a step stored before it was kept",
    )
    state_coder: str | None = Field(
        default=None, description="who coded the state: the observer's username, or the coder a sensor named"
    )
    robot_status: RobotStatus | None = Field(
        default=None,
        description="how the robot (or the operator) answered the action: done, failed, timeout (no answer "
        "in time) or stopped (the emergency stop); null: no robot, or no answer yet",
    )
    robot_done_at: UTCTime | None = Field(default=None, description="when the robot's answer came")

    def blinded(self) -> Self:
        """The step as a study's participant sees it: a Wizard-of-Oz step (``chosen``, nothing was
        proposed) says nothing of the learner that watched."""
        if self.decision is not DecisionKind.CHOSEN:
            return self
        hidden = ("proposed_action", "scores", "confidence", "proposed_counts")
        return self.model_copy(update=dict.fromkeys(hidden))


class DecisionOut(StepOut):
    """The outcome of a decision and the next proposal."""

    next_proposal: ProposalOut | None

    @classmethod
    def of(cls, outcome: Any) -> DecisionOut:
        """From the live layer's outcome (a step and the proposal after it)."""
        step = StepOut.model_validate(outcome.step)
        nxt = outcome.next_proposal
        proposal = None if nxt is None else ProposalOut.model_validate(nxt)
        return cls.model_construct(
            step.model_fields_set | {"next_proposal"}, **dict(step), next_proposal=proposal
        )

    def blinded(self) -> Self:
        """The step and the next proposal as a study's participant sees them."""
        step, nxt = super().blinded(), self.next_proposal
        return step if nxt is None else step.model_copy(update={"next_proposal": nxt.blinded()})


class ExclusionOut(StepOut):
    """The excluded step, and whether the learner forgets it (before its next decision)."""

    learner_forgets: bool = Field(
        description="the learner drops the step and relearns (sparc); false: the exclusion is stored "
        "for exports and retraining, but this learner cannot take it back (paper, an ended session)"
    )

    @classmethod
    def of(cls, exclusion: Any) -> ExclusionOut:
        """From the live layer's exclusion (the stored step and what the learner does)."""
        step = StepOut.model_validate(exclusion.step)
        return cls.model_construct(
            step.model_fields_set | {"learner_forgets"},
            **dict(step),
            learner_forgets=exclusion.learner_forgets,
        )


class SnapshotOut(Out):
    """The first event of every stream: everything needed to draw the session from scratch."""

    seq: int
    server_time: UTCTime
    session: SessionOut
    proposal: ProposalOut | None
    history: list[StepOut]

    def blinded(self) -> Self:
        """The snapshot as a study's participant sees it while the study keeps its blind."""
        return self.model_copy(
            update={
                "session": self.session.blinded(),
                "proposal": None if self.proposal is None else self.proposal.blinded(),
                "history": [step.blinded() for step in self.history],
            }
        )


class StepEventOut(BaseModel):
    """A ``step`` event: the executed step and the session after it."""

    seq: int
    step: StepOut
    session: SessionOut


class ProposalEventOut(BaseModel):
    """A ``proposal`` event: the new pending proposal."""

    seq: int
    proposal: ProposalOut


class StatusEventOut(BaseModel):
    """A ``status`` event: the session after a pause, resume or end."""

    seq: int
    session: SessionOut


class ErrorOut(BaseModel):
    detail: Any


class ModelsOut(BaseModel):
    """The pretrained models one may start a session from."""

    models: list[str]


def model_name(name: Annotated[ModelName, Query(description="the model's name in the models folder")]) -> str:
    """The ``name`` query parameter of an upload."""
    return name
