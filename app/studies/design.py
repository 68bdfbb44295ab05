"""A study's design: its conditions, how many participants, and who meets the conditions in which order.

A study is written once, as a TOML file (``docs/studies.md``), and the same file both simulates
the study (``sparc study simulate``) and creates it (``sparc study create``)::

    name = "SPARC vs Wizard-of-Oz"
    protocol = "You will supervise a robot playing a sorting game with a child..."
    participants = 12
    practice_steps = 20          # optional practice session before the first condition
    debrief = false              # optional: after the last questionnaire, the participant learns more

    [[conditions]]
    name = "sparc"
    learner = "sparc"
    child = "high"               # or { motivation_threshold = 0.7, engagement_threshold = 0.5 }
    steps = 300
    countdown_s = 3.0

    [[conditions]]
    name = "wizard"
    learner = "wizard"
    child = "high"
    steps = 300

Orders are a balanced Latin square (Williams, 1949): each condition comes in each position
equally often and follows each other condition equally often, so that learning and fatigue
(first-order carry-over) are spread evenly over the conditions. With an even number of
conditions the square has as many rows as conditions; with an odd number it has twice as many
(the square and its mirror). Participant k (from 0) takes row ``k mod rows``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.domain import (
    NAME_MAX,
    PAPER_CHILDREN,
    Condition,
    InvalidSpec,
    LearnerName,
    SessionSpec,
    SupervisorKind,
)
from app.sessions.spec import new_spec

#: A study's learners: the session learners, and the Wizard-of-Oz operator (nothing is proposed).
STUDY_LEARNERS: tuple[str, ...] = (*LearnerName.values(), "wizard")
#: The session settings a condition may give besides its countdown, passed to its sessions as they are.
POLICY_SETTINGS = ("countdown_policy", "countdown_min_s", "countdown_max_s", "confirm_below")
#: The bounds of a study file (the API's schema says them too: ``app/web/study_schemas.py``).
MAX_CONDITIONS = 8
MAX_PARTICIPANTS = 500
MAX_STEPS = 100_000
MAX_PRACTICE_STEPS = 1_000
MAX_PROTOCOL = 20_000


class StudyError(ValueError):
    """A study file or request that cannot be a study; the message names the first problem."""


@dataclass(frozen=True, slots=True)
class ConditionDesign:
    """One condition: a session template every participant meets once."""

    name: str
    learner: str
    child: str | tuple[float, float]
    """A paper child's name, or custom (motivation, engagement) thresholds."""
    steps: int
    """The session ends itself after this many steps."""
    countdown_s: float | None = 3.0
    """The supervisor's window (``None``: wait for a decision; a ``wizard`` session always waits)."""
    policy: dict[str, Any] = field(default_factory=dict)
    """Further countdown-policy settings, passed to the session as they are."""


@dataclass(frozen=True, slots=True)
class StudyDesign:
    """A study: its conditions, its size and its instructions."""

    name: str
    conditions: tuple[ConditionDesign, ...]
    participants: int
    protocol: str = ""
    practice_steps: int = 0
    debrief: bool = False
    """After their last questionnaire, the participant is told which condition each session was and
    may open their sessions' reviews (the expert's choices); ``False``: they never learn either."""

    def orders(self) -> list[tuple[str, ...]]:
        """The balanced Latin square's rows, as condition names."""
        names = [c.name for c in self.conditions]
        return [tuple(names[i] for i in row) for row in balanced_latin_square(len(names))]

    def order_of(self, participant: int) -> tuple[str, ...]:
        """The order of conditions of participant ``participant`` (0 for P01)."""
        rows = self.orders()
        return rows[participant % len(rows)]

    def condition(self, name: str) -> ConditionDesign:
        """The condition named ``name``."""
        for c in self.conditions:
            if c.name == name:
                return c
        raise StudyError(f"the study has no condition {name!r}")


def balanced_latin_square(n: int) -> list[list[int]]:
    """Williams' design for ``n`` conditions: ``n`` rows if ``n`` is even, ``2n`` if odd."""
    if n < 1:
        raise StudyError("a study needs at least one condition")
    first = [0]
    low, high = 1, n - 1
    while len(first) < n:
        first.append(low)
        low += 1
        if len(first) < n:
            first.append(high)
            high -= 1
    rows = [[(c + r) % n for c in first] for r in range(n)]
    if n % 2:
        rows += [list(reversed(row)) for row in rows]
    return rows


def code_of(participant: int) -> str:
    """A participant's code: P01, P02, … (P100 and on past 99)."""
    return f"P{participant + 1:02d}"


# -- reading a design -------------------------------------------------------------------------


def load(path: str | Path) -> StudyDesign:
    """A study design from a TOML file; :class:`StudyError` names what is wrong."""
    try:
        raw = Path(path).read_bytes()
    except OSError as err:
        raise StudyError(f"cannot read the study file {str(path)!r}: {err.strerror or err}") from None
    return from_dict(read_toml(raw, str(path)))


def read_toml(raw: bytes, source: str) -> dict[str, Any]:
    """A study file's values from its bytes (a file, an upload); :class:`StudyError` if it is not TOML."""
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise StudyError(f"{source!r} is not a valid TOML file: {err}") from None


def from_dict(data: dict[str, Any]) -> StudyDesign:
    """A study design from plain values (a TOML file, or the API's body)."""
    _only(data, {"name", "protocol", "participants", "practice_steps", "debrief", "conditions"}, "the study")
    name = _text(data.get("name"), "the study's name")
    raw = data.get("conditions")
    if not isinstance(raw, list) or not raw:
        raise StudyError("a study needs a list of conditions ([[conditions]] in a study file)")
    if len(raw) > MAX_CONDITIONS:
        raise StudyError(f"a study has at most {MAX_CONDITIONS} conditions, got {len(raw)}")
    conditions = tuple(_condition(c, i) for i, c in enumerate(raw))
    names = [c.name for c in conditions]
    if len(set(names)) != len(names):
        raise StudyError(f"condition names must differ, got {names}")
    protocol = data.get("protocol", "")
    if not isinstance(protocol, str) or len(protocol) > MAX_PROTOCOL:
        raise StudyError(f"protocol must be a text of at most {MAX_PROTOCOL:,} characters")
    participants = _int(data.get("participants", 12), "participants", 1, MAX_PARTICIPANTS)
    practice = _int(data.get("practice_steps", 0), "practice_steps", 0, MAX_PRACTICE_STEPS)
    debrief = data.get("debrief", False)
    if not isinstance(debrief, bool):
        raise StudyError(f"debrief must be true or false, got {debrief!r}")
    return StudyDesign(name, conditions, participants, protocol, practice, debrief)


def spec_of(condition: ConditionDesign, name: str) -> SessionSpec:
    """A condition's session settings (``wizard``: the ``sparc`` learner, watching)."""
    wizard = condition.learner == "wizard"
    try:
        return new_spec(
            name=name,
            child=condition.child,
            learner="sparc" if wizard else condition.learner,
            countdown_s=None if wizard else condition.countdown_s,
            supervisor_kind=SupervisorKind.PERSON,
            condition=Condition.WIZARD if wizard else Condition.SUPERVISED,
            coach=False,  # the issue: coach mode is off in studies (the expert shows only in results)
            **condition.policy,
        )
    except InvalidSpec as exc:
        raise StudyError(f"condition {condition.name!r}: {exc}") from None


def _condition(raw: Any, index: int) -> ConditionDesign:
    where = f"condition {index + 1}"
    if not isinstance(raw, dict):
        raise StudyError(f"{where} must be a table of settings")
    _only(raw, {"name", "learner", "child", "steps", "countdown_s", *POLICY_SETTINGS}, where)
    name = _text(raw.get("name"), f"the name of {where}")
    where = f"condition {name!r}"
    learner = raw.get("learner", "sparc")
    if learner not in STUDY_LEARNERS:
        raise StudyError(f"{where}: unknown learner {learner!r}: expected one of {', '.join(STUDY_LEARNERS)}")
    steps = _int(raw.get("steps"), f"{where}: steps", 1, MAX_STEPS)
    # A wizard session always waits: the operator chooses every action, nothing runs by itself.
    countdown = None if learner == "wizard" else raw.get("countdown_s", 3.0)
    policy = {k: raw[k] for k in POLICY_SETTINGS if k in raw}
    condition = ConditionDesign(
        name, learner, _child(raw.get("child", "high"), where), steps, countdown, policy
    )
    spec_of(condition, name)  # the session settings are checked where they are declared: the spec
    return condition


def _child(raw: Any, where: str) -> str | tuple[float, float]:
    """A paper child's name, or the two thresholds (their bounds are the spec's)."""
    if isinstance(raw, str):
        if raw not in {p.value for p in PAPER_CHILDREN}:
            names = ", ".join(p.value for p in PAPER_CHILDREN)
            raise StudyError(f"{where}: unknown child {raw!r}: expected one of {names} or thresholds")
        return raw
    if isinstance(raw, dict):
        _only(raw, {"motivation_threshold", "engagement_threshold"}, f"{where}: child")
        return (raw.get("motivation_threshold"), raw.get("engagement_threshold"))  # type: ignore[return-value]
    raise StudyError(f"{where}: child must be high, asymmetric, low or two thresholds")


def _only(data: dict[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise StudyError(
            f"{where}: unknown setting {', '.join(unknown)} (known: {', '.join(sorted(allowed))})"
        )


def _text(value: Any, what: str) -> str:
    if not isinstance(value, str) or not 0 < len(value.strip()) <= NAME_MAX:
        raise StudyError(f"{what} must be 1 to {NAME_MAX} characters, got {value!r}")
    return value.strip()


def _int(value: Any, what: str, low: int, high: int) -> int:
    if isinstance(value, float) and value.is_integer():
        value = int(value)  # a whole number written 7.0 (as the API takes it)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise StudyError(f"{what} must be a whole number in [{low}, {high}], got {value!r}")
    return value
