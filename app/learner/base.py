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


@runtime_checkable
class HasPrior(Protocol):
    """A learner that can treat what it has learnt as prior knowledge for a new child (sparc)."""

    def as_prior(self) -> None:
        """Mark everything learnt so far as prior knowledge (``docs/learners.md``)."""
        ...


@runtime_checkable
class Forgets(Protocol):
    """A learner that can take back one decision it learnt from (sparc: out of its replay, relearnt)."""

    def forget(self, obs: np.ndarray, executed_action: int) -> bool:
        """Forget the newest kept decision ``(obs, executed_action)``; whether one was kept."""
        ...


@runtime_checkable
class Standardises(Protocol):
    """A learner that standardises its inputs: states are compared in that space (warnings)."""

    def standardise(self, states: np.ndarray) -> np.ndarray:
        """States ``(n, 3)`` as the learner's network sees them now, float64.

        Affine per input (a scale and an offset each): the warnings take the distance of two states
        as their difference times the scale (:mod:`app.sessions.warnings`).
        """
        ...


def targets(action: int) -> np.ndarray:
    """The paper's labels: +1 for the executed action, -1 for the others."""
    t = -np.ones(N_ACTIONS, dtype=np.float32)
    t[int(action)] = 1.0
    return t


def as_input(obs: np.ndarray) -> torch.Tensor:
    """An observation as a float32 tensor of 3 values (``ValueError`` otherwise)."""
    import torch

    arr = np.asarray(obs, dtype=np.float32).reshape(-1)
    if not arr.flags.writeable:  # torch.from_numpy warns on read-only arrays
        arr = arr.copy()
    if arr.shape != (3,):
        raise ValueError(f"expected an observation of 3 values, got shape {np.shape(obs)}")
    return torch.from_numpy(arr)


def configure_torch() -> None:
    """One thread for torch: the networks are tiny and more threads only burn CPU.

    Called where a process starts (the CLI, the server's lifespan, worker processes, the tests),
    never at import. If torch is not loaded yet it is not imported for this (a command that never
    trains should not pay for torch): ``OMP_NUM_THREADS`` tells it when it is.
    """
    import os
    import sys

    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    else:
        os.environ.setdefault("OMP_NUM_THREADS", "1")


def seeded_generator(seed: int | None) -> torch.Generator:
    """A torch generator of its own, so learners never touch torch's global RNG."""
    import torch

    g = torch.Generator()
    g.manual_seed(0 if seed is None else int(seed))
    return g
