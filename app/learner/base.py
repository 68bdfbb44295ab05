"""What every learner shares: the interface, the paper's targets and seeding."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from app.domain import N_ACTIONS, Proposal

if TYPE_CHECKING:  # torch is imported by the learners that need it, not by `import app.learner`
    import torch


@runtime_checkable
class Learner(Protocol):
    """A learner proposes an action per observation and learns from every executed action."""

    name: str

    def propose(self, obs: np.ndarray) -> Proposal:
        """Scores per action, the winner (winner-takes-all) and a confidence in [0, 1]."""
        ...

    def learn(self, obs: np.ndarray, executed_action: int) -> None:
        """One online update: target +1 for the executed action, -1 for the others."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit for bit: weights, optimiser, RNG, data."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""
        ...


def targets(action: int) -> np.ndarray:
    """The paper's labels: +1 for the executed action, -1 for the others."""
    t = -np.ones(N_ACTIONS, dtype=np.float32)
    t[int(action)] = 1.0
    return t


def seeded_generator(seed: int | None) -> torch.Generator:
    """A torch generator of its own, so learners never touch torch's global RNG."""
    import torch

    g = torch.Generator()
    g.manual_seed(0 if seed is None else int(seed))
    return g
