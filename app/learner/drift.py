"""The sparc learner's drift detector: a rate of interventions that stays up once the child is learnt.

A child whose thresholds drift slowly makes the supervisor override the proposal more often than
one who stays put (4-5 % of decisions against about 1 %), but never in a run: the change detector
(``change.py``) does not see it. This detector is told of every decision, overridden or not
(:meth:`DriftDetector.update`), keeps the rate of overrides as an exponential average over about
``window`` decisions and, once ``warmup`` decisions have passed (a child being learnt is
overridden often), says the child drifts (``drift_detected``) from when the rate rises above
``on`` until it falls below ``off``. What a detected drift turns on lowers the rate: ``off`` well
below ``on`` (0: until :meth:`restart`) keeps it from turning itself off. A river-style detector
(``update`` then ``drift_detected``), its state a plain dict.
"""

from __future__ import annotations

from typing import Any


class DriftDetector:
    """``drift_detected`` while the override rate, after ``warmup`` decisions, has gone above
    ``on`` and not fallen below ``off`` since. ``on = 1``: never."""

    def __init__(self, *, on: float = 0.035, off: float = 0.0, window: int = 250, warmup: int = 400) -> None:
        if not 0.0 <= off <= on <= 1.0:
            raise ValueError(f"a drift detector needs 0 <= off <= on <= 1, got off={off!r}, on={on!r}")
        if window <= 0 or warmup < 0:
            raise ValueError(f"a drift detector needs window > 0 and warmup >= 0, got {window!r}, {warmup!r}")
        self.on, self.off, self.window, self.warmup = on, off, window, warmup
        self.rate = 0.0
        """The override rate (an exponential average over about ``window`` decisions)."""
        self.seen = 0
        """Decisions since the start or :meth:`restart`."""
        self.drift_detected = False
        """Whether the child is taken to drift now."""

    def update(self, overridden: bool) -> None:
        """One decision: whether the supervisor overrode the proposal."""
        self.seen += 1
        self.rate += (float(overridden) - self.rate) / self.window
        if self.on >= 1.0 or self.seen <= self.warmup:
            self.drift_detected = False
        elif self.rate > self.on:
            self.drift_detected = True
        elif self.rate < self.off:
            self.drift_detected = False

    def restart(self) -> None:
        """Watch afresh: a new child, or a detected change (whose overrides are not a drift)."""
        self.rate, self.seen, self.drift_detected = 0.0, 0, False

    def state_dict(self) -> dict[str, Any]:
        """The rate, the decisions seen and whether it fires."""
        return {"rate": self.rate, "seen": self.seen, "drifting": self.drift_detected}

    def load_state_dict(self, state: dict[str, Any] | None) -> None:
        """Restore :meth:`state_dict`'s output (``None``: a state saved before the detector)."""
        state = state or {}
        self.rate = float(state.get("rate", 0.0))
        self.seen = int(state.get("seen", 0))
        self.drift_detected = bool(state.get("drifting", False))
