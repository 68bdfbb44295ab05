"""The JSON API's bodies: the contract scripted supervisors rely on.

Requests are validated strictly. Responses are read straight off the objects the layers below
hand out (``from_attributes``): a :class:`~app.store.SessionInfo`, the engine's
:class:`~app.engine.StepRecord`, the live layer's pending proposal and outcome. The types below say
how those look on the wire (actions by name, states and scores keyed by name, times in UTC), so no
route converts anything by hand.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal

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
    WithJsonSchema,
    model_validator,
)

from app.domain import (
    ACTION_NAMES,
    COUNTDOWN_MAX_S,
    COUNTDOWN_MIN_S,
    NAME_MAX,
    PAPER_CHILDREN,
    SCALED_MAX_S,
    SCALED_MIN_S,
    SEED_LIMIT,
    STATE_NAMES,
    Action,
    Condition,
    CountdownPolicy,
    DecisionKind,
    GuardSettings,
    LearnerName,
    NoticeKind,
    ProfileName,
    SessionSpec,
    Status,
    SupervisorKind,
    WaitReason,
    WarningReason,
)
from app.sessions.model_files import MODEL_NAME
from app.sessions.spec import UNSET, new_spec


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
# Numbers are strict: "7", true and 1 for true are not numbers (a bool is an int to Python).
Threshold = Annotated[float, Strict(), Field(ge=0.0, le=1.0, allow_inf_nan=False)]
Countdown = Annotated[float, Strict(), Field(ge=COUNTDOWN_MIN_S, le=COUNTDOWN_MAX_S, allow_inf_nan=False)]
ModelName = Annotated[
    str, Field(pattern=f"^{MODEL_NAME.pattern}$", description="a model's name (GET /api/models)")
]
NamedChild = Annotated[
    ProfileName, WithJsonSchema({"type": "string", "enum": [p.value for p in PAPER_CHILDREN]})
]


class _Out(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class StateOut(_Out):
    performance: float
    engagement: float
    motivation: float


State = Annotated[StateOut, BeforeValidator(_keyed(STATE_NAMES))]


# -- requests ---------------------------------------------------------------------------------


class ChildThresholds(BaseModel):
    """A custom child: the thresholds a proposition needs to be a good classification."""

    model_config = ConfigDict(extra="forbid")

    motivation_threshold: Threshold
    engagement_threshold: Threshold


_GUARD = GuardSettings()


class GuardIn(BaseModel):
    """The attention guard's settings (``docs/supervision.md``); 0 or null turns a rule off."""

    model_config = ConfigDict(extra="forbid", from_attributes=True)

    window: Annotated[int, Strict(), Field(ge=1, le=1000)] = _GUARD.window
    pause_after_timeouts: Annotated[int, Strict(), Field(ge=0, le=1000)] = _GUARD.pause_after_timeouts
    rubber_stamp_ms: Annotated[float, Strict(), Field(ge=0, le=10_000, allow_inf_nan=False)] = (
        _GUARD.rubber_stamp_ms
    )
    rubber_stamp_streak: Annotated[int, Strict(), Field(ge=0, le=1000)] = _GUARD.rubber_stamp_streak
    ask_above_refusal: Threshold | None = _GUARD.ask_above_refusal


class SessionCreate(BaseModel):
    """``POST /api/sessions``: omitted fields take their defaults (``countdown_s``: the server's)."""

    model_config = ConfigDict(extra="forbid")

    name: Annotated[str, Field(min_length=1, max_length=NAME_MAX)] | None = None
    child: NamedChild | ChildThresholds = ProfileName.HIGH
    learner: LearnerName = LearnerName.SPARC
    seed: Annotated[int, Strict(), Field(ge=0, lt=SEED_LIMIT)] | None = None
    countdown_s: Countdown | None = None
    supervisor_kind: SupervisorKind = SupervisorKind.API
    pretrained: ModelName | None = None
    countdown_policy: CountdownPolicy = CountdownPolicy.FIXED
    countdown_min_s: Countdown = SCALED_MIN_S
    countdown_max_s: Countdown = SCALED_MAX_S
    confirm_below: Threshold = 0.0
    guard: GuardIn = Field(default_factory=GuardIn)
    coach: Annotated[bool, Strict()] | None = Field(
        default=None, description="coach mode; null: on for a trainee, else off"
    )
    condition: Literal[Condition.SUPERVISED, Condition.WIZARD] = Condition.SUPERVISED
    change_at: Annotated[int, Strict(), Field(ge=1, lt=SEED_LIMIT)] | None = None
    change_to: NamedChild | None = None

    @model_validator(mode="after")
    def _min_not_above_max(self) -> SessionCreate:
        if self.countdown_min_s > self.countdown_max_s:
            raise ValueError(
                f"countdown_min_s ({self.countdown_min_s}) must not be more than countdown_max_s "
                f"({self.countdown_max_s})"
            )
        return self

    def spec(self, default_countdown_s: float | None, default_coach: bool = False) -> SessionSpec:
        """The new session's validated settings, with the defaults filled in."""
        child: str | tuple[float, float]
        if isinstance(self.child, ChildThresholds):
            child = (self.child.motivation_threshold, self.child.engagement_threshold)
        else:
            child = self.child
        return new_spec(
            name=self.name,
            child=child,
            learner=self.learner,
            seed=self.seed,
            countdown_s=self.countdown_s if "countdown_s" in self.model_fields_set else UNSET,
            default_countdown_s=default_countdown_s,
            supervisor_kind=self.supervisor_kind,
            pretrained=self.pretrained,
            countdown_policy=self.countdown_policy,
            countdown_min_s=self.countdown_min_s,
            countdown_max_s=self.countdown_max_s,
            confirm_below=self.confirm_below,
            guard=self.guard.model_dump(),
            coach=default_coach if self.coach is None else self.coach,
            condition=self.condition,
            change=(self.change_at, self.change_to),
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

    reason: Annotated[str, Field(min_length=1, max_length=500)]


# -- responses --------------------------------------------------------------------------------


class ChildOut(_Out):
    profile: ProfileName
    motivation_threshold: float
    engagement_threshold: float


def _spec(field: str) -> Any:
    return Field(validation_alias=AliasPath("spec", field))


class NoticeOut(_Out):
    kind: NoticeKind
    step: int = Field(description="the step at which the notice came")
    message: str


class AttentionOut(_Out):
    """The attention guard's rolling figures (``docs/supervision.md``)."""

    proposals: int = Field(description="decided proposals in the rolling window")
    refusal_rate: float
    good_refused: int = Field(description="overrides of a proposal the child's rule says was right")
    rubber_stamps: int = Field(description="accepts faster than guard.rubber_stamp_ms")
    rubber_stamp_streak: int
    consecutive_timeouts: int
    asking: bool = Field(description="proposals require confirmation: the refusal rate is high")
    notices: list[NoticeOut]


class WarningOut(_Out):
    """An earlier step in a similar state where the proposed action went badly."""

    step: int
    session_id: str
    reason: WarningReason
    distance: float = Field(description="in the learner's standardised input space")


class SessionOut(_Out):
    """A session: its settings, status and counters."""

    id: str
    name: str
    status: Status
    step: int = Field(validation_alias="step_count", description="steps executed")
    child: ChildOut = Field(validation_alias="spec")
    learner: LearnerName = _spec("learner")
    seed: int = _spec("seed")
    countdown_s: float | None = _spec("countdown_s")
    interventions: int
    intervention_rate: float
    created_at: UTCTime
    ended_at: UTCTime | None
    condition: Condition = _spec("condition")
    supervisor_kind: SupervisorKind = _spec("supervisor_kind")
    pretrained: str | None = _spec("pretrained")
    pending_proposal_id: str | None
    owner: str | None = Field(default=None, description="who created the session (null: a batch run)")
    countdown_policy: CountdownPolicy = _spec("countdown_policy")
    countdown_min_s: float = _spec("countdown_min_s")
    countdown_max_s: float = _spec("countdown_max_s")
    confirm_below: float = _spec("confirm_below")
    guard: GuardIn = _spec("guard")
    coach: bool = _spec("coach")
    attention: AttentionOut | None = Field(description="null unless the session is live")
    change_at: int | None = _spec("change_at")
    change_to: ProfileName | None = _spec("change_to")


class ProposalOut(_Out):
    """The pending proposal; ``deadline`` is absolute (null: no countdown, wait for a decision)."""

    proposal_id: str
    step: int
    state: State
    action: ActionName | None = Field(description="null in a wizard session: nothing is proposed")
    scores: PerAction
    confidence: float
    deadline: UTCTime | None
    proposed_at: UTCTime
    countdown_s: float | None = Field(description="the same as window_s (kept for older clients)")
    window_s: float | None = Field(description="the window it was given; null: it waits for a decision")
    requires_confirmation: bool
    waits_because: WaitReason | None = Field(
        description="why it waits: no_countdown, unsure (confidence below confirm_below), asking (the "
        "attention guard); null when it has a window"
    )
    warnings: list[WarningOut]


class StepOut(_Out):
    """One executed step, with the cumulative counts the charts draw."""

    step: int
    proposal_id: str | None = Field(description="null for steps stored by batch runs")
    state: State
    proposed_action: ActionName
    scores: PerAction
    confidence: float
    decision: DecisionKind
    executed_action: ActionName
    intervened: bool
    state_after: State
    decided_at: UTCTime | None
    decided_by: str | None = Field(default=None, description="who decided; null: a time-out or a batch run")
    response_time_ms: float | None
    interventions: int = Field(description="interventions of the session up to and including this step")
    proposed_counts: CountPerAction = Field(description="proposals per action up to and including this step")
    window_s: float | None = Field(description="the window the proposal was given; null: none")
    requires_confirmation: bool
    excluded: bool = Field(description="the supervisor took back what the learner learnt from it")
    exclusion_reason: str | None
    excluded_at: UTCTime | None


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


class SnapshotOut(_Out):
    """The first event of every stream: everything needed to draw the session from scratch."""

    seq: int
    server_time: UTCTime
    session: SessionOut
    proposal: ProposalOut | None
    history: list[StepOut]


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
