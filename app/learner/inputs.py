"""The sparc learner's input standardiser: running mean and deviation of the states seen.

Under supervision a child's states gather near the supervisor's boundaries; standardising each
input by the running mean and standard deviation (Welford) of every state learnt from spreads
that region over the inputs' range. The same affine map applies to a bare input ``(..., 3)`` and
to a replay row ``(..., 6)`` (its one-hot part passes through), as one ``addcmul``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from app.domain import N_ACTIONS

N_INPUTS = 3


class Standardiser:
    """``x -> (x - mean) / max(floor, std)`` per input, from the states added so far.

    ``enabled=False``: the identity (the statistics are still kept, so turning it on later
    or reading :meth:`state_dict` sees every state).
    """

    def __init__(self, *, enabled: bool = True, floor: float = 0.02) -> None:
        self.enabled = enabled
        self.floor = floor
        self.count = 0
        """States the statistics count for (:meth:`shorten` may lower it)."""
        self.mean = [0.0] * N_INPUTS
        self._m2 = [0.0] * N_INPUTS
        # offset + row * scale over a whole replay row (the one-hot part: offset 0, scale 1).
        self._offset = torch.zeros(N_INPUTS + N_ACTIONS)
        self._scale = torch.ones(N_INPUTS + N_ACTIONS)
        # numpy views of the same memory, for cheap writes of a few values.
        self._offset_np, self._scale_np = self._offset.numpy(), self._scale.numpy()
        self._affine = {
            N_INPUTS: (self._offset[:N_INPUTS], self._scale[:N_INPUTS]),
            N_INPUTS + N_ACTIONS: (self._offset, self._scale),
        }

    def add(self, values: list[float]) -> None:
        """Count one more state (three floats) in the running statistics (Welford's update)."""
        if not self.enabled:
            return
        self.count += 1
        for i, value in enumerate(values):
            delta = value - self.mean[i]
            self.mean[i] += delta / self.count
            self._m2[i] += delta * (value - self.mean[i])
        self._refresh()

    def shorten(self, count: int) -> None:
        """Let the statistics count for at most ``count`` states, their mean and deviation kept:
        they then follow the next states within a few dozen (a new child, a detected change)."""
        if self.count > count:
            factor = count / self.count
            self._m2 = [v * factor for v in self._m2]
            self.count = count
            if self.enabled:
                self._refresh()

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Standardised inputs: ``x`` is ``(..., 3)`` or replay rows ``(..., 6)``."""
        if not self.enabled:
            return x
        offset, scale = self._affine[x.shape[-1]]
        return torch.addcmul(offset, x, scale)

    def standardise(self, states: np.ndarray) -> np.ndarray:
        """States ``(n, 3)`` as the networks see them now, float64."""
        x = np.asarray(states, dtype=np.float64).reshape(-1, N_INPUTS)
        if not self.enabled:
            return x
        scale = self._scale_np[:N_INPUTS].astype(np.float64)
        return x * scale + self._offset_np[:N_INPUTS].astype(np.float64)

    def _refresh(self) -> None:
        n = self.count
        for i in range(N_INPUTS):
            scale = 1.0 / max(self.floor, math.sqrt(self._m2[i] / n))
            self._scale_np[i] = scale
            self._offset_np[i] = -self.mean[i] * scale

    def state_dict(self) -> dict[str, Any]:
        """The count, mean and sum of squared deviations (python floats)."""
        return {"count": self.count, "mean": list(self.mean), "m2": list(self._m2)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output."""
        self.count = int(state["count"])
        self.mean = [float(v) for v in state["mean"]]
        self._m2 = [float(v) for v in state["m2"]]
        if self.enabled and self.count:
            self._refresh()
