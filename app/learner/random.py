"""The paper's baseline: uniform random proposals; it learns nothing."""

from __future__ import annotations

from typing import Any

import numpy as np

from app.domain import N_ACTIONS, Proposal


class RandomLearner:
    """Proposes an action uniformly at random, whatever it is told."""

    name = "random"

    def __init__(self, seed: int | None = None) -> None:
        self.seed = seed
        self._rng = np.random.default_rng(seed)

    def propose(self, obs: np.ndarray) -> Proposal:
        """A uniform draw; the scores are one-hot and the confidence is chance, 1/3."""
        action = int(self._rng.integers(N_ACTIONS))
        scores = tuple(1.0 if a == action else -1.0 for a in range(N_ACTIONS))
        return Proposal(action, scores, 1.0 / N_ACTIONS)

    def learn(self, obs: np.ndarray, executed_action: int) -> None:
        """Nothing to learn."""

    def state_dict(self) -> dict[str, Any]:
        """The RNG state."""
        return {"name": self.name, "seed": self.seed, "rng": self._rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the RNG state."""
        self._rng.bit_generator.state = state["rng"]
