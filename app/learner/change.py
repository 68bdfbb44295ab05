"""The sparc learner's change detector: a run of surprises after a settled spell.

On a child who does not change, surprises (the executed action is not the proposal) come rarely
and where the learner is unsure, near a boundary. When the supervisor's rule changes (another
child, a change of mind) they come in a run, and where it was sure. The detector is told of every
surprise (:meth:`ChangeDetector.update`, with the decision's clock and the learner's confidence)
and says when such a run follows a settled spell; a river-style detector: ``update`` then
``drift_detected``.
"""

from __future__ import annotations

from typing import Any


class ChangeDetector:
    """A change: ``surprises`` surprises within ``window`` decisions, or ``confident_surprises``
    of them made at a confidence of at least ``confident``, after a settled spell: over the
    ``gap`` decisions before the window at most ``settled`` of them were surprises, and at least
    ``window + gap`` decisions after the start, the last change or :meth:`restart`.

    ``surprises = 0``: never.
    """

    def __init__(
        self,
        *,
        surprises: int = 4,
        confident_surprises: int = 2,
        confident: float = 0.99,
        window: int = 10,
        gap: int = 150,
        settled: float = 0.06,
    ) -> None:
        self.surprises, self.confident_surprises, self.confident = surprises, confident_surprises, confident
        self.window, self.gap, self.settled = window, gap, settled
        self.changes = 0
        """Changes detected since the start or the last :meth:`restart` of a new child."""
        self.last_change = 0
        """The clock of the last change (or restart)."""
        self.drift_detected = False
        """Whether the last :meth:`update` detected a change."""
        self.run_start = 0
        """The clock of the first surprise of the run that made the last change."""
        self._clocks: list[int] = []
        self._confident_clocks: list[int] = []

    def update(self, clock: int, confidence: float) -> bool:
        """A surprise at decision ``clock``, made at this confidence; whether it makes a change."""
        self.drift_detected = False
        if self.surprises == 0:
            return False
        horizon = self.window + self.gap
        clocks = [t for t in self._clocks if clock - t < horizon] + [clock]
        self._clocks = clocks
        confident = [t for t in self._confident_clocks if clock - t < self.window]
        if confidence >= self.confident:
            confident.append(clock)
        self._confident_clocks = confident
        run = [t for t in clocks if clock - t < self.window]
        settled = len(clocks) - len(run) <= self.settled * self.gap
        enough = len(run) >= self.surprises or 0 < self.confident_surprises <= len(confident)
        if not enough or not settled or clock - self.last_change < horizon:
            return False
        self.run_start = run[0]
        self.restart(clock)
        self.changes += 1
        self.drift_detected = True
        return True

    def restart(self, clock: int, *, new_child: bool = False) -> None:
        """Watch afresh from ``clock``: after a change, or a new child (then the count of changes
        starts again: a change seen in the retraining on shuffled earlier children is not one
        of the new child's)."""
        self.last_change, self._clocks, self._confident_clocks = clock, [], []
        if new_child:
            self.changes = 0

    def since_change(self, clock: int) -> int | None:
        """Decisions since the last detected change (``None``: none detected)."""
        return clock - self.last_change if self.changes else None

    def state_dict(self) -> dict[str, Any]:
        """The surprises in view, the last change and the count of changes."""
        return {
            "surprises": list(self._clocks),
            "confident": list(self._confident_clocks),
            "last": self.last_change,
            "count": self.changes,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (missing keys: a learner before any change)."""
        self._clocks = [int(t) for t in state.get("surprises", [])]
        self._confident_clocks = [int(t) for t in state.get("confident", [])]
        self.last_change = int(state.get("last", 0))
        self.changes = int(state.get("count", 0))
