"""The shared vocabulary: actions, state variables, proposals and decisions.

Every layer imports this module and nothing else from its siblings, so that the child model,
the learners and the supervisors stay independent of each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Literal


class Action(IntEnum):
    """The robot's actions, in the order of the learners' outputs and of ``Discrete(3)``."""

    ENCOURAGEMENT = 0
    WAVING = 1
    PROPOSITION = 2

    @property
    def label(self) -> str:
        """The lower-case name used in the API, the exports and the pages."""
        return self.name.lower()

    @classmethod
    def parse(cls, value: str | int) -> Action:
        """An action from its index or its name; ``ValueError`` names the valid ones."""
        if isinstance(value, int) and not isinstance(value, bool):
            try:
                return cls(value)
            except ValueError:
                pass
        elif isinstance(value, str):
            try:
                return cls[value.strip().upper()]
            except KeyError:
                pass
        raise ValueError(f"unknown action {value!r}: expected one of {', '.join(ACTION_NAMES)}")


ACTION_NAMES: tuple[str, ...] = tuple(a.label for a in Action)
N_ACTIONS = len(Action)

#: The observation's components, in order.
STATE_NAMES: tuple[str, ...] = ("performance", "engagement", "motivation")

DecisionKind = Literal["accepted", "overridden", "timed_out", "autonomous"]
"""How the executed action came about.

- ``accepted``: the supervisor actively confirmed the proposal.
- ``overridden``: the supervisor chose another action; it ran instead.
- ``timed_out``: the countdown ran out with no response; the proposal ran (a passive acceptance).
- ``autonomous``: nobody was asked to decide (conditions ``unsupervised`` and ``autonomous``).
"""
DECISION_KINDS: tuple[str, ...] = ("accepted", "overridden", "timed_out", "autonomous")

Condition = Literal["supervised", "unsupervised", "autonomous"]
CONDITIONS: tuple[str, ...] = ("supervised", "unsupervised", "autonomous")


@dataclass(frozen=True, slots=True)
class Proposal:
    """What a learner proposes for one observation."""

    action: int
    """The proposed action (index into :class:`Action`), the winner of ``scores``."""
    scores: tuple[float, ...]
    """One score per action, as the learner computes it (the paper's MLP outputs, in [-1, 1])."""
    confidence: float
    """How sure the learner is of ``action``, in [0, 1]."""


@dataclass(frozen=True, slots=True)
class Decision:
    """A supervisor's answer to one proposal.

    A supervisor may return a plain action index (a decision taken at once) or ``None`` (it let
    the countdown run out); it returns a ``Decision`` when it wants to say how long it took.
    """

    action: int | None
    """The action the supervisor wants, or ``None`` for no response (the proposal runs)."""
    response_time_ms: float | None = None
    """How long the supervisor took to answer, if known."""
