"""Warnings before actions that went badly: earlier setbacks in a similar state, found by distance.

A *setback* is a step where the proposed action was overridden (the supervisor refused it), or
where the action that ran was followed by a fall in performance. A new proposal of action ``a`` in
state ``s`` carries a warning for every setback of ``a`` whose state lies within ``radius`` of
``s`` in the learner's standardised input space, engagement and motivation only
(``docs/supervision.md`` has the choice of space, inputs and radius, measured): for the ``sparc``
learner its own running standardisation (:class:`~app.learner.base.Standardises`), for the others
each input divided by the standard deviation of a uniform [0, 1] value. The nearest ``limit``
come first.

Setbacks come from the session itself as it goes, and from the sessions the session's model was
trained on (``sparc retrain``), as the paper suggests ("even if for a different child").
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

from app.domain import N_ACTIONS, DecisionKind, ProposalWarning, WarningReason
from app.engine import State, StepRecord

if TYPE_CHECKING:
    from app.learner import Learner

#: Distance (in standard deviations of the inputs) within which an earlier state counts as similar.
RADIUS = 0.25
#: The inputs compared: engagement and motivation. Performance drifts up over a whole session, so
#: with it a setback of 300 steps ago is far away though the child was in the same state of mind;
#: without it, recall is about five times higher for 2-3 points of precision (``bench/assist.py``).
INPUTS: tuple[int, ...] = (1, 2)
#: Warnings per proposal, nearest first.
LIMIT = 3
#: The standard deviation of a uniform [0, 1] value: the scale of a learner that does not standardise.
UNIFORM_SD = 1.0 / math.sqrt(12.0)


def setbacks_of(record: StepRecord) -> list[tuple[int, WarningReason]]:
    """The (action, reason) setbacks a step is: its proposal overridden, its performance fallen.

    The override of an excluded step is no setback (the supervisor took it back as a slip); a fall
    in performance happened all the same.
    """
    found: list[tuple[int, WarningReason]] = []
    if record.decision is DecisionKind.OVERRIDDEN and not record.excluded:
        found.append((int(record.proposed_action), WarningReason.OVERRIDDEN))
    if record.reward < 0:
        found.append((int(record.executed_action), WarningReason.PERFORMANCE_FELL))
    return found


class WarningIndex:
    """Setbacks by action, searchable by state; one per live session (and per benchmark run)."""

    def __init__(self, *, radius: float = RADIUS, limit: int = LIMIT, use: tuple[int, ...] = INPUTS):
        if not radius > 0 or limit <= 0:
            raise ValueError(f"radius and limit must be positive, got {radius!r} and {limit!r}")
        if not use or any(i not in range(3) for i in use):
            raise ValueError(f"use names the inputs compared, some of 0, 1 and 2, got {use!r}")
        self.radius, self.limit, self.use = float(radius), int(limit), list(use)
        # The inputs compared as a slice where they are consecutive (numpy's fancy indexing costs
        # more than the search at these sizes).
        consecutive = self.use == list(range(self.use[0], self.use[-1] + 1))
        self._pick: slice | np.ndarray = (
            slice(self.use[0], self.use[-1] + 1) if consecutive else np.array(self.use)
        )
        # Per action: the setbacks' states (the inputs compared only) as the columns of a buffer that
        # doubles when full (a proposal searches them all, and a live session adds one nearly every
        # step; one row per input keeps numpy's loops long), and their references.
        self._states = [self._empty(16) for _ in range(N_ACTIONS)]
        self._refs: list[list[tuple[str, int, WarningReason]]] = [[] for _ in range(N_ACTIONS)]

    def __len__(self) -> int:
        return sum(len(refs) for refs in self._refs)

    def observe(self, session_id: str, record: StepRecord) -> None:
        """Keep the setbacks of a decided step."""
        for action, reason in setbacks_of(record):
            n, states = len(self._refs[action]), self._states[action]
            if n == states.shape[1]:
                states = self._states[action] = np.concatenate([states, np.empty_like(states)], axis=1)
            states[:, n] = [record.state[i] for i in self.use]
            self._refs[action].append((session_id, record.step, reason))

    def observe_all(self, steps: Iterable[tuple[str, StepRecord]]) -> None:
        """Keep the setbacks of many ``(session id, step)`` (``Store.setbacks``)."""
        for session_id, record in steps:
            self.observe(session_id, record)

    def forget_override(self, session_id: str, step: int) -> None:
        """Drop the override of a step that was excluded (a slip is no warning)."""
        for action in range(N_ACTIONS):
            refs = self._refs[action]
            keep = [i for i, ref in enumerate(refs) if ref != (session_id, step, WarningReason.OVERRIDDEN)]
            if len(keep) != len(refs):
                kept = self._states[action][:, keep]
                self._states[action] = np.concatenate([kept, self._empty(16)], axis=1)
                self._refs[action] = [refs[i] for i in keep]

    def warnings(
        self, state: State, action: int, learner: Learner | None = None
    ) -> tuple[ProposalWarning, ...]:
        """The setbacks of ``action`` near ``state``, nearest first (at most ``limit``).

        The learner's standardisation is affine per input (``Standardises``), so the distance of
        two standardised states is their difference times its scale: one product per proposal,
        not the standardisation of every setback.
        """
        refs = self._refs[int(action)]
        if not refs:
            return ()
        here = np.asarray(state, dtype=np.float64)[self._pick, None]
        diff = self._states[int(action)][:, : len(refs)] - here
        diff *= _scale(learner)[self._pick, None]
        diff *= diff
        squared = diff[0]
        for more in diff[1:]:
            squared = squared + more
        (near,) = (squared <= self.radius * self.radius).nonzero()
        if near.size == 0:
            return ()
        # Nearest first; at equal distance the most recent first: sorted by (squared distance, minus
        # the index), in Python (there are a few; numpy's sqrt, lexsort and indexing cost more).
        found = sorted(zip(squared[near].tolist(), (-near).tolist(), strict=True))[: self.limit]
        return tuple(ProposalWarning(refs[-i][1], refs[-i][0], refs[-i][2], math.sqrt(sq)) for sq, i in found)

    def _empty(self, rows: int) -> np.ndarray:
        return np.empty((len(self.use), rows), dtype=np.float64)


_UNIT = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
_UNIFORM_SCALE = np.full(3, 1.0 / UNIFORM_SD)


def _scale(learner: Learner | None) -> np.ndarray:
    """Per input, how much a difference of 1 is in the learner's standardised space."""
    # What ``isinstance(learner, Standardises)`` checks, without the runtime Protocol check's
    # 17-61 us per call on Python 3.11 (this runs for every proposal).
    standardise = getattr(learner, "standardise", None)
    if callable(standardise):
        zero, one = np.asarray(standardise(_UNIT), dtype=np.float64)
        return one - zero
    return _UNIFORM_SCALE
