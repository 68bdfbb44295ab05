"""A session's settings: ``SessionSpec``, the value every layer passes along, and the attention
guard's settings it carries.

This is the one declaration of each setting: its type and bound (``app.domain.bounds``), its
default and its description (the docstring under it). :meth:`SessionSpec.validate` checks them
with pydantic; the JSON API's request and response models, the new-session form and the study
file's conditions are derived from these fields, not written again. The store reads and writes a
session's row by these fields' names; the columns' SQL types are the store's own
(``app/store/models.py``: storage is SQL only).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from functools import cache
from typing import Annotated, Any, ClassVar, Self

from pydantic import ConfigDict, Field, Strict, TypeAdapter, ValidationError

from app.domain.bounds import Flag, Name, PaperChild, Seconds, Share, first_problem
from app.domain.vocabulary import (
    PAPER_CHILDREN,
    SCALED_MAX_S,
    SCALED_MIN_S,
    SEED_LIMIT,
    Condition,
    CountdownPolicy,
    LearnerName,
    ProfileName,
    RobotKind,
    StateSource,
    SupervisorKind,
    Vocabulary,
)

# Every field is checked each time (``revalidate_instances``); its docstring is its description.
_CHECKED = ConfigDict(revalidate_instances="always", use_attribute_docstrings=True)

#: A count of the attention guard's (0 turns its rule off).
Count = Annotated[int, Strict(), Field(ge=0, le=1000)]


class InvalidSpec(ValueError):
    """A session's settings are out of range or unknown; the message names the first bad one."""


class Grouped:
    """A group of a session's settings kept together as one JSON object (the guard's, the robot's)."""

    __slots__ = ()
    group: ClassVar[str]
    """The group's name in the session's settings."""

    @classmethod
    def of(cls, value: object) -> Self:
        """From itself, ``None`` (the defaults) or a dict of overrides; names the unknown keys.

        The values are checked with the rest of the spec (:meth:`SessionSpec.validate`)."""
        if value is None or isinstance(value, cls):
            return value or cls()
        if not isinstance(value, dict):
            raise InvalidSpec(f"{cls.group} must be a dict of settings, got {type(value).__name__}")
        known = [f.name for f in fields(cls)]  # type: ignore[arg-type]
        unknown = ", ".join(sorted(set(value) - set(known)))
        if unknown:
            raise InvalidSpec(f"unknown {cls.group} setting {unknown}: expected some of {', '.join(known)}")
        return cls(**value)

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain JSON values."""
        return {f.name: getattr(self, f.name) for f in fields(self)}  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True)
class GuardSettings(Grouped):
    """The attention guard's settings (``docs/supervision.md``): what it watches and when it
    acts; 0 (or null) turns a rule off."""

    __pydantic_config__ = ConfigDict(**_CHECKED, extra="forbid")
    group: ClassVar[str] = "guard"

    window: Annotated[int, Strict(), Field(ge=1, le=1000)] = 20
    """Decided proposals in the rolling figures."""
    pause_after_timeouts: Count = 10
    """After this many time-outs in a row the session pauses itself (0: never)."""
    rubber_stamp_ms: Annotated[float, Strict(), Field(ge=0.0, le=10_000.0, allow_inf_nan=False)] = 300.0
    """An accept faster than this (ms) is a rubber stamp (a fixation to read a word, ~250 ms,
    plus a key press; ``docs/supervision.md`` cites the sources)."""
    rubber_stamp_streak: Count = 5
    """After this many rubber stamps in a row the supervisor gets a notice (0: never)."""
    ask_above_refusal: Share | None = None
    """When the refusal rate of a full window reaches this, proposals require confirmation
    (null: never; off by default, see ``docs/supervision.md``)."""


#: An MQTT broker's address: ``mqtt://host`` or ``mqtt://host:port``, the port in 1..65535 (no
#: path, no user).
BROKER_URL = (
    r"^mqtt://[A-Za-z0-9_.\-]+"
    r"(:([1-9][0-9]{0,3}|[1-5][0-9]{4}|6[0-4][0-9]{3}|65[0-4][0-9]{2}|655[0-2][0-9]|6553[0-5]))?$"
)
#: An MQTT topic prefix: letters, digits and ``_ - .``, segments joined by ``/`` (no wildcards).
TOPIC_PREFIX = r"^[A-Za-z0-9_.\-]+(/[A-Za-z0-9_.\-]+)*$"


@dataclass(frozen=True, slots=True)
class RobotSettings(Grouped):
    """Where a session's executed action goes (``docs/robots.md``): the simulated child only, a
    robot over MQTT, or a person who performs it and confirms."""

    __pydantic_config__ = ConfigDict(**_CHECKED, extra="forbid")
    group: ClassVar[str] = "robot"

    kind: RobotKind = RobotKind.SIMULATED
    """``simulated`` (nothing to wait for), ``mqtt`` (a robot answers ``done``) or ``operator``
    (a person performs the action and says so on the page)."""
    broker: Annotated[str, Field(min_length=1, max_length=500, pattern=BROKER_URL)] | None = None
    """The MQTT broker, ``mqtt://host:port``: the robot's (required for ``mqtt``), and where an
    observed child's sensors may publish observations (with any kind)."""
    prefix: Annotated[str, Field(min_length=1, max_length=100, pattern=TOPIC_PREFIX)] = "sparc"
    """The topics' prefix: ``{prefix}/{session_id}/action`` and so on."""
    robot_timeout_s: Annotated[float, Strict(), Field(ge=0.1, le=3600.0, allow_inf_nan=False)] = 15.0
    """How long the session waits for the robot's (or the operator's) answer before it pauses."""

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "kind", RobotKind.parse(self.kind, what="robot kind"))
        except ValueError as exc:
            raise InvalidSpec(f"robot: {exc}") from None

    @property
    def answers(self) -> bool:
        """Whether the session waits for an answer after each action (a robot or an operator)."""
        return self.kind is not RobotKind.SIMULATED


@dataclass(frozen=True, slots=True)
class SessionSpec:
    """A session's settings: everything needed to rebuild its child and learner from scratch.

    Names are parsed into the vocabulary's enums and a named child's thresholds are filled in,
    so a spec that exists is complete; :meth:`validate` checks the ranges.
    """

    __pydantic_config__ = _CHECKED

    name: Name
    """The session's name, as people see it."""
    profile: ProfileName = ProfileName.HIGH
    """The paper's children (``high``, ``asymmetric``, ``low``) or ``custom``."""
    motivation_threshold: Share | None = None
    """The motivation a proposition needs; ``None`` takes the named profile's."""
    engagement_threshold: Share | None = None
    """The engagement a proposition needs; ``None`` takes the named profile's."""
    learner: LearnerName = LearnerName.SPARC
    """Who proposes: ``sparc``, ``paper`` (the paper's learner) or ``random`` (``docs/learners.md``)."""
    learner_config: dict[str, Any] = field(default_factory=dict)
    """Overrides of the learner's config dataclass (JSON values)."""
    seed: Annotated[int, Strict(), Field(ge=0, lt=SEED_LIMIT)] = 0
    """Seeds the child's reset and the learner."""
    countdown_s: Seconds | None = 3.0
    """The supervisor's window per proposal (s); null: wait for an explicit decision."""
    condition: Condition = Condition.SUPERVISED
    """``supervised``: the supervisor accepts or overrides; ``wizard`` (Wizard-of-Oz): nothing is
    proposed, the supervisor names every action and the learner watches (``docs/studies.md``)."""
    supervisor_kind: SupervisorKind = SupervisorKind.PERSON
    """Who decides, recorded with the session: a ``person``, a ``script`` or an ``api`` client."""
    pretrained: Annotated[str, Field(min_length=1)] | None = None
    """Where the model the learner started from came from (``sparc retrain``); null: scratch."""
    countdown_policy: CountdownPolicy = CountdownPolicy.FIXED
    """``fixed``: every window is ``countdown_s``; ``scaled``: it grows as the learner's confidence
    falls (``docs/supervision.md``)."""
    countdown_min_s: Seconds = SCALED_MIN_S
    """The scaled policy's window for a proposal of confidence 1 (at most ``countdown_max_s``)."""
    countdown_max_s: Seconds = SCALED_MAX_S
    """The scaled policy's window for a proposal of confidence 0 (at least ``countdown_min_s``)."""
    confirm_below: Share = 0.0
    """Below this confidence a proposal waits for an explicit accept or override, with either
    policy (0: never)."""
    guard: GuardSettings = field(default_factory=GuardSettings)
    """The attention guard's settings (a dict of overrides is accepted)."""
    coach: Flag = False
    """Coach mode: after each step the live page says what the expert (the simulated child's own
    rule) would have done and why (``docs/coaching.md``); off, it shows nothing of the expert."""
    change_at: Annotated[int, Strict(), Field(ge=1, lt=SEED_LIMIT)] | None = None
    """From this step on (0-based) the simulated child is ``change_to`` (``docs/child-model.md``);
    null: it never changes. Give both or neither."""
    change_to: PaperChild | None = None
    """The paper's child the simulated child becomes at ``change_at``."""
    drift: Annotated[float, Strict(), Field(ge=-1.0, le=1.0, allow_inf_nan=False)] | None = None
    """The simulated child's thresholds drift by this over ``drift_steps`` steps, the supervisor
    following them (to 0.95 where they would pass 1; ``app.sim.ThresholdDrift``,
    ``docs/child-model.md``); null or 0: they do not drift."""
    drift_steps: Annotated[int, Strict(), Field(ge=1, lt=SEED_LIMIT)] = 1000
    """Over how many steps the thresholds drift (then they stay)."""
    observation_noise: Annotated[float, Strict(), Field(ge=0.0, le=0.5, allow_inf_nan=False)] = 0.0
    """The learner sees the child's state plus Gaussian noise of this standard deviation per value;
    the supervisor and the expert judge the true state (0: the learner sees the state)."""
    source: StateSource = StateSource.SIMULATED
    """Where the child's state comes from: ``simulated`` (the simulated child) or ``observed`` (an
    observer's page, the API or MQTT send observations; ``docs/robots.md``). An observed child has
    no expert: no coaching, no expert rows or columns."""
    settle_s: Annotated[float, Strict(), Field(ge=0.0, le=600.0, allow_inf_nan=False)] = 3.0
    """Observed child: after the action is done, the step's state after is the first observation
    that comes; with none within this many seconds, the latest one (the child looked the same)."""
    robot: RobotSettings = field(default_factory=RobotSettings)
    """Where the executed action goes (a dict of settings is accepted; ``docs/robots.md``)."""

    def __post_init__(self) -> None:
        for name, vocabulary in _VOCABULARIES.items():
            value = getattr(self, name)
            if value is None and name == "change_to":
                continue
            try:
                object.__setattr__(self, name, vocabulary.parse(value))
            except ValueError as exc:
                raise InvalidSpec(f"change_to: {exc}" if name == "change_to" else str(exc)) from None
        object.__setattr__(self, "guard", GuardSettings.of(self.guard))
        object.__setattr__(self, "robot", RobotSettings.of(self.robot))
        try:
            object.__setattr__(self, "source", StateSource.parse(self.source, what="state source"))
        except ValueError as exc:
            raise InvalidSpec(str(exc)) from None
        named = PAPER_CHILDREN.get(self.profile)
        if named is not None:
            if self.motivation_threshold is None:
                object.__setattr__(self, "motivation_threshold", named[0])
            if self.engagement_threshold is None:
                object.__setattr__(self, "engagement_threshold", named[1])

    @property
    def thresholds(self) -> tuple[float, float]:
        """(motivation, engagement) thresholds of the child."""
        assert self.motivation_threshold is not None and self.engagement_threshold is not None
        return (float(self.motivation_threshold), float(self.engagement_threshold))

    @property
    def change_thresholds(self) -> tuple[float, float] | None:
        """(motivation, engagement) thresholds of the child after ``change_at`` (``None``: no change)."""
        return None if self.change_to is None else PAPER_CHILDREN[self.change_to]

    def validate(self) -> SessionSpec:
        """The spec, checked: :class:`InvalidSpec` names the first bad setting."""
        try:
            checked = _adapter().validate_python(self)
        except ValidationError as exc:
            raise InvalidSpec(first_problem(exc)) from None
        for name in ("motivation_threshold", "engagement_threshold"):
            if getattr(self, name) is None:
                raise InvalidSpec(f"{name} must be a number in [0, 1] for a custom child, got None")
        if self.countdown_min_s > self.countdown_max_s:
            raise InvalidSpec(
                f"countdown_min_s ({self.countdown_min_s}) must not be more than countdown_max_s "
                f"({self.countdown_max_s})"
            )
        if (self.change_at is None) != (self.change_to is None):
            raise InvalidSpec("change_at and change_to go together: give both or neither")
        robot = self.robot
        if robot.kind is RobotKind.MQTT and robot.broker is None:
            raise InvalidSpec("robot.broker is needed for an MQTT robot: mqtt://host:port")
        if self.observed:
            simulated_only = {"coach": self.coach, "change_at": self.change_at, "drift": self.drift}
            simulated_only["observation_noise"] = self.observation_noise or None
            named = [name for name, value in simulated_only.items() if value]
            if named:
                raise InvalidSpec(
                    f"{', '.join(named)} {'is' if len(named) == 1 else 'are'} the simulated child's: "
                    "an observed child has no expert rule, no change and no noise of ours"
                )
        return checked

    @property
    def observed(self) -> bool:
        """The child's state comes from observations (an observer, the API, MQTT), not the simulation."""
        return self.source is StateSource.OBSERVED

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain JSON values (enums as their names)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Grouped):
                value = value.as_dict()
            out[f.name] = dict(value) if isinstance(value, dict) else value
        return out


_VOCABULARIES: dict[str, type[Vocabulary]] = {
    "profile": ProfileName,
    "learner": LearnerName,
    "condition": Condition,
    "supervisor_kind": SupervisorKind,
    "countdown_policy": CountdownPolicy,
    "change_to": ProfileName,
}


@cache
def _adapter() -> TypeAdapter[SessionSpec]:
    # Built on first use, not at import (nothing runs at import).
    return TypeAdapter(SessionSpec)
