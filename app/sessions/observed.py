"""An observed child: the environment of a session whose state comes from people and sensors.

A live session with ``source: observed`` is a real child in a room. Nothing here simulates them:
the environment only keeps the latest observation it was shown (:meth:`ObservedChild.observe`,
called by :meth:`~app.engine.Interaction.observe`) and hands it back. The engine's step then
"executes" the action by returning that state: the live layer delivers the action to the robot and
fills in the step's state after from the first observation once the action is done
(``docs/robots.md``). Replaying a stored session shows it each step's stored state before the step,
so the learner makes the same proposals again.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The state an observed child is assumed to be in before anyone has coded it (never proposed on:
#: a session waits for its first observation).
UNSEEN = (0.5, 0.5, 0.5)


class ObservedChild:
    """A Gymnasium-shaped environment whose observations come from outside."""

    def __init__(self) -> None:
        self._latest = np.asarray(UNSEEN, dtype=np.float32)

    def observe(self, state: Any) -> None:
        """The child's state as last coded."""
        self._latest = np.asarray(state, dtype=np.float32).reshape(3)

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Nothing to reset: the child is who they are."""
        return self._latest.copy(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """The action is the robot's to perform: the state is as last seen, no reward yet."""
        return self._latest.copy(), 0.0, False, False, {}

    def get_state(self) -> dict[str, Any]:
        """What a checkpoint keeps: the latest observation."""
        return {"latest": [float(v) for v in self._latest]}

    def set_state(self, saved: dict[str, Any]) -> None:
        """Back to a checkpoint's latest observation."""
        self.observe(saved["latest"])
