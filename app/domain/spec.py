"""A session's settings: ``SessionSpec``, the value every layer passes along, checked here with
nothing but the vocabulary; and the attention guard's settings it carries."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from app.domain.vocabulary import (
    COUNTDOWN_MAX_S,
    COUNTDOWN_MIN_S,
    NAME_MAX,
    PAPER_CHILDREN,
    SCALED_MAX_S,
    SCALED_MIN_S,
    SEED_LIMIT,
    Condition,
    CountdownPolicy,
    LearnerName,
    ProfileName,
    SupervisorKind,
    Vocabulary,
)


class InvalidSpec(ValueError):
    """A session's settings are out of range or unknown; the message names the first bad one."""


@dataclass(frozen=True, slots=True)
class GuardSettings:
    """What the attention guard watches and when it acts; 0 (or ``None``) turns a rule off."""

    window: int = 20
    """Decided proposals in the rolling figures."""
    pause_after_timeouts: int = 10
    """After this many time-outs in a row the session pauses itself (0: never)."""
    rubber_stamp_ms: float = 300.0
    """An accept faster than this is a rubber stamp (a fixation to read a word, ~250 ms, plus a
    key press; ``docs/supervision.md`` cites the sources)."""
    rubber_stamp_streak: int = 5
    """After this many rubber stamps in a row the supervisor gets a notice (0: never)."""
    ask_above_refusal: float | None = None
    """When the refusal rate of a full window reaches this, proposals require confirmation
    (``None``: never; off by default, see ``docs/supervision.md``)."""

    def __post_init__(self) -> None:
        for name in ("window", "pause_after_timeouts", "rubber_stamp_streak"):
            value, low = getattr(self, name), int(name == "window")
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 1000:
                raise InvalidSpec(f"guard.{name} must be an integer in [{low}, 1000], got {value!r}")
        if not _number(self.rubber_stamp_ms, 0.0, 10_000.0):
            raise InvalidSpec(f"guard.rubber_stamp_ms must be in [0, 10000] ms, got {self.rubber_stamp_ms!r}")
        ask = self.ask_above_refusal
        if ask is not None and not _number(ask, 0.0, 1.0):
            raise InvalidSpec(f"guard.ask_above_refusal must be a number in [0, 1] or None, got {ask!r}")

    @classmethod
    def of(cls, value: object) -> GuardSettings:
        """From itself, ``None`` (the defaults) or a dict of overrides; names the unknown keys."""
        if value is None or isinstance(value, cls):
            return value or cls()
        if not isinstance(value, dict):
            raise InvalidSpec(f"guard must be a dict of settings, got {type(value).__name__}")
        known = [f.name for f in fields(cls)]
        unknown = ", ".join(sorted(set(value) - set(known)))
        if unknown:
            raise InvalidSpec(f"unknown guard setting {unknown}: expected some of {', '.join(known)}")
        return cls(**value)

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain JSON values."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True, slots=True)
class SessionSpec:
    """A session's settings: everything needed to rebuild its child and learner from scratch.

    Names are parsed into the vocabulary's enums and a named child's thresholds are filled in,
    so a spec that exists is complete; :meth:`validate` checks the ranges.
    """

    name: str
    profile: ProfileName = ProfileName.HIGH
    """The paper's children (``high``, ``asymmetric``, ``low``) or ``custom``."""
    motivation_threshold: float | None = None
    """The child's thresholds; ``None`` takes the named profile's."""
    engagement_threshold: float | None = None
    learner: LearnerName = LearnerName.SPARC
    learner_config: dict[str, Any] = field(default_factory=dict)
    """Overrides of the learner's config dataclass (JSON values)."""
    seed: int = 0
    """Seeds the child's reset and the learner."""
    countdown_s: float | None = 3.0
    """The supervisor's window per proposal; ``None``: wait for an explicit decision."""
    condition: Condition = Condition.SUPERVISED
    supervisor_kind: SupervisorKind = SupervisorKind.PERSON
    pretrained: str | None = None
    """Where the model the learner started from came from (``sparc retrain``); ``None``: scratch."""
    countdown_policy: CountdownPolicy = CountdownPolicy.FIXED
    """``fixed``: every window is ``countdown_s``; ``scaled``: it grows as the confidence falls."""
    countdown_min_s: float = SCALED_MIN_S
    """The scaled policy's window for a proposal of confidence 1."""
    countdown_max_s: float = SCALED_MAX_S
    """The scaled policy's window for a proposal of confidence 0."""
    confirm_below: float = 0.0
    """Below this confidence a proposal waits for an explicit decision, with either policy (0: never)."""
    guard: GuardSettings = field(default_factory=GuardSettings)
    """The attention guard's settings (a dict of overrides is accepted)."""
    coach: bool = False
    """Coach mode: after each step the live page says what the expert (the simulated child's own
    rule) would have done and why (``docs/coaching.md``); off, it shows nothing of the expert."""
    change_at: int | None = None
    """From this step on (0-based) the simulated child is ``change_to``; ``None``: it never changes."""
    change_to: ProfileName | None = None
    """The paper's child the simulated child becomes at ``change_at``."""
    drift: float | None = None
    """The simulated child's thresholds drift by this over ``drift_steps`` steps (to 0.95 where
    they would pass 1; ``app.sim.ThresholdDrift``); ``None``: they do not drift."""
    drift_steps: int = 1000
    """Over how many steps the thresholds drift (then they stay)."""
    observation_noise: float = 0.0
    """The learner sees the child's state plus N(0, this) per value; the rule judges the true state."""

    def __post_init__(self) -> None:
        if self.change_to is not None:
            try:
                object.__setattr__(self, "change_to", ProfileName.parse(self.change_to))
            except ValueError as exc:
                raise InvalidSpec(f"change_to: {exc}") from None
        for name, vocabulary in _VOCABULARIES.items():
            try:
                object.__setattr__(self, name, vocabulary.parse(getattr(self, name)))
            except ValueError as exc:
                raise InvalidSpec(str(exc)) from None
        object.__setattr__(self, "guard", GuardSettings.of(self.guard))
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

    def validate(self) -> SessionSpec:
        """Raise :class:`InvalidSpec` naming the first bad setting; returns the spec."""
        if not isinstance(self.name, str) or not 0 < len(self.name.strip()) <= NAME_MAX:
            raise InvalidSpec(f"name must be 1 to {NAME_MAX} characters, got {self.name!r}")
        for name in ("motivation_threshold", "engagement_threshold"):
            if not _number(getattr(self, name), 0.0, 1.0):
                raise InvalidSpec(f"{name} must be a number in [0, 1], got {getattr(self, name)!r}")
        if not isinstance(self.learner_config, dict):
            raise InvalidSpec(f"learner_config must be a dict, got {type(self.learner_config).__name__}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < SEED_LIMIT:
            raise InvalidSpec(f"seed must be an integer in [0, 2^63), got {self.seed!r}")
        if self.countdown_s is not None and not _number(self.countdown_s, COUNTDOWN_MIN_S, COUNTDOWN_MAX_S):
            raise InvalidSpec(
                f"countdown_s must be a number of seconds in [{COUNTDOWN_MIN_S}, {COUNTDOWN_MAX_S}] "
                f"or None, got {self.countdown_s!r}"
            )
        if self.pretrained is not None and not (isinstance(self.pretrained, str) and self.pretrained):
            raise InvalidSpec(f"pretrained must be a non-empty text or None, got {self.pretrained!r}")
        self._validate_policy()
        if not isinstance(self.coach, bool):
            raise InvalidSpec(f"coach must be true or false, got {self.coach!r}")
        self._validate_change()
        self._validate_harder_child()
        return self

    def _validate_harder_child(self) -> None:
        """The drifting child's and the noisy view's settings."""
        if self.drift is not None and (not _number(self.drift, -1.0, 1.0) or self.drift == 0):
            raise InvalidSpec(f"drift must be a non-zero number in [-1, 1] or None, got {self.drift!r}")
        steps = self.drift_steps
        if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= SEED_LIMIT:
            raise InvalidSpec(f"drift_steps must be a positive integer, got {steps!r}")
        if not _number(self.observation_noise, 0.0, 0.5):
            raise InvalidSpec(
                f"observation_noise must be a standard deviation in [0, 0.5], got {self.observation_noise!r}"
            )

    def _validate_change(self) -> None:
        if (self.change_at is None) != (self.change_to is None):
            raise InvalidSpec("change_at and change_to go together: give both or neither")
        at = self.change_at
        if at is not None and (isinstance(at, bool) or not isinstance(at, int) or not 1 <= at <= SEED_LIMIT):
            raise InvalidSpec(f"change_at must be a positive integer step, got {at!r}")
        if self.change_to is ProfileName.CUSTOM:
            raise InvalidSpec("change_to must be one of the paper's children: high, asymmetric, low")

    @property
    def change_thresholds(self) -> tuple[float, float] | None:
        """(motivation, engagement) thresholds of the child after ``change_at`` (``None``: no change)."""
        return None if self.change_to is None else PAPER_CHILDREN[self.change_to]

    def _validate_policy(self) -> None:
        for name in ("countdown_min_s", "countdown_max_s"):
            if not _number(getattr(self, name), COUNTDOWN_MIN_S, COUNTDOWN_MAX_S):
                raise InvalidSpec(
                    f"{name} must be a number of seconds in [{COUNTDOWN_MIN_S}, {COUNTDOWN_MAX_S}], "
                    f"got {getattr(self, name)!r}"
                )
        if self.countdown_min_s > self.countdown_max_s:
            raise InvalidSpec(
                f"countdown_min_s ({self.countdown_min_s}) must not be more than countdown_max_s "
                f"({self.countdown_max_s})"
            )
        if not _number(self.confirm_below, 0.0, 1.0):
            raise InvalidSpec(f"confirm_below must be a number in [0, 1], got {self.confirm_below!r}")

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain JSON values (enums as their names)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, GuardSettings):
                value = value.as_dict()
            out[f.name] = dict(value) if isinstance(value, dict) else value
        return out


_VOCABULARIES: dict[str, type[Vocabulary]] = {
    "profile": ProfileName,
    "learner": LearnerName,
    "condition": Condition,
    "supervisor_kind": SupervisorKind,
    "countdown_policy": CountdownPolicy,
}


def _number(value: object, low: float, high: float) -> bool:
    return (
        not isinstance(value, bool)
        and isinstance(value, int | float)
        and math.isfinite(value)
        and low <= value <= high
    )
