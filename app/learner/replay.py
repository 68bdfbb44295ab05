"""The sparc learner's replay: every decision kept, and the minibatches drawn from them.

Every update trains on the newest decision plus draws from past ones, so an early correction is
never forgotten and the last label does not drown the others. Each minibatch column draws
uniformly from a range of the kept decisions: column 0 is the newest; a share of the rest
(``recent_share``) draws from the last ``recent_window``; the others from all of them, or, with a
``half_life``, by recency (a truncated exponential of the age): where the supervisor's wishes
move slowly (a child who drifts), the old decisions no longer outvote the current ones.

After :meth:`mark_prior` (a new child, or a detected change) the first ``prior`` decisions are
*prior* ones: they make up ``strength / (strength + new)`` of each minibatch, ``new`` counting the
decisions since; ``only_new`` draws none of them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from app.domain import N_ACTIONS
from app.learner.inputs import N_INPUTS

WIDTH = N_INPUTS + N_ACTIONS
"""A kept decision: the raw input, then the one-hot executed action."""


class Replay:
    """The kept decisions and how minibatches are drawn from them."""

    def __init__(
        self,
        *,
        members: int,
        batch_size: int = 128,
        recent_share: float = 0.5,
        recent_window: int = 200,
        half_life: int = 0,
    ) -> None:
        self.members, self.batch_size = members, batch_size
        self.recent_share, self.recent_window, self.half_life = recent_share, recent_window, half_life
        self.decisions = 0
        """How many decisions are kept."""
        self.prior = 0
        """How many of them, the first ones, are prior ones (:meth:`mark_prior`)."""
        self.strength = 0.0
        """The prior decisions' strength in the minibatches (0: none drawn once there are new ones)."""
        self._rows = torch.zeros((0, WIDTH))
        self._grow(256)
        self._eye = torch.eye(N_ACTIONS)
        # Column j draws uniformly from [low[j], low[j] + span[j]) (numpy views for cheap writes).
        self._low = torch.zeros(batch_size, dtype=torch.float64)
        self._span = torch.zeros(batch_size, dtype=torch.float64)
        self._low_np, self._span_np = self._low.numpy(), self._span.numpy()
        self._recent_columns = round((batch_size - 1) * recent_share)

    # -- keeping ---------------------------------------------------------------------------

    def add(self, values: list[float], action: int) -> None:
        """Keep one decision: its raw input (three floats) and the executed action."""
        n = self.decisions
        if n == len(self._rows):  # grow by doubling: every decision is kept
            self._grow(2 * n)
        row = self._rows_np[n]
        row[:N_INPUTS] = values
        row[N_INPUTS + action] = 1.0
        self.decisions = n + 1

    def rows(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Kept decisions ``start:stop`` as a float32 numpy view ``(n, 6)`` (do not write to it)."""
        return self._rows_np[start : self.decisions if stop is None else stop]

    def states(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Their inputs ``(n, 3)``."""
        return self.rows(start, stop)[:, :N_INPUTS]

    def actions(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Their executed actions ``(n,)``."""
        return self.rows(start, stop)[:, N_INPUTS:].argmax(axis=1)

    def mark_prior(self, decisions: int, strength: float) -> None:
        """The first ``decisions`` become prior ones, of this strength."""
        self.prior, self.strength = decisions, float(strength)

    def forget(self, values: torch.Tensor, action: int) -> bool:
        """Drop the newest non-prior decision of this input and action; whether there was one."""
        n, first = self.decisions, self.prior
        rows = self._rows[first:n]
        match = (rows[:, :N_INPUTS] == values).all(dim=1) & (rows[:, N_INPUTS + action] == 1.0)
        hits = torch.nonzero(match).flatten()
        if hits.numel() == 0:
            return False
        i = first + int(hits[-1])
        self._rows[i : n - 1] = self._rows[i + 1 : n].clone()
        self._rows[n - 1] = 0.0
        self.decisions = n - 1
        return True

    def supersede(self, radius: float, standardise: Callable[[torch.Tensor], torch.Tensor]) -> int:
        """Drop the prior decisions within ``radius`` of the newest (in standardised inputs) that
        chose another action than it; how many were dropped."""
        n = self.decisions
        p = min(self.prior, n - 1)
        action = int(self._rows_np[n - 1, N_INPUTS:].argmax())
        rows = standardise(self._rows[:n])
        distance = (rows[:p, :N_INPUTS] - rows[n - 1, :N_INPUTS]).square().sum(dim=1)
        drop = (distance < radius**2) & (self._rows[:p, N_INPUTS + action] == 0.0)
        dropped = int(drop.sum())
        if dropped:
            keep = torch.ones(n, dtype=torch.bool)
            keep[:p] = ~drop
            self._rows[: n - dropped] = self._rows[:n][keep]
            self._rows[n - dropped : n] = 0.0
            self.prior -= dropped
            self.decisions = n - dropped
        return dropped

    # -- drawing ---------------------------------------------------------------------------

    def minibatch(
        self, generator: torch.Generator, *, only_new: bool = False, ages: bool = False
    ) -> torch.Tensor:
        """Per member the rows of a minibatch ``(members, b, 6)``, raw: the newest decision, then
        draws (every decision once while they are no more than ``batch_size``). ``ages``: a
        seventh column, each row's age (how many decisions were kept after it)."""
        n, k, b, p = self.decisions, self.members, self.batch_size, self.prior
        if p and n > p:
            new = n - p
            if self.strength == 0.0 and new <= b:  # no prior one is drawn: as a fresh learner
                return self._all(p, ages).expand(k, new, -1)
            strength = 0.0 if only_new else self.strength
            q = round((b - 1) * strength / (strength + new))
            r = round((b - 1 - q) * self.recent_share)
            self._low_np[1 : q + 1], self._span_np[1 : q + 1] = 0.0, p
            start, span = q + 1, new
        elif n <= b:
            return self._all(0, ages).expand(k, n, -1)
        else:
            p, r, start, span = 0, self._recent_columns, 1, n - 1
        recent_low = max(p, n - 1 - self.recent_window)
        self._low_np[0], self._span_np[0] = n - 1, 0.0
        self._low_np[start : start + r], self._span_np[start : start + r] = recent_low, n - 1 - recent_low
        self._low_np[start + r :], self._span_np[start + r :] = p, span
        u = torch.rand((k, b), generator=generator, dtype=torch.float64)
        self._by_recency(u, start + r)
        index = torch.addcmul(self._low, u, self._span).long()  # floor: values are >= 0
        rows = torch.index_select(self._rows, 0, index.view(-1)).view(k, b, -1)
        if not ages:
            return rows
        age = (n - 1 - index).to(rows.dtype).unsqueeze(2)
        return torch.cat((rows, age), dim=2)

    def _all(self, start: int, ages: bool) -> torch.Tensor:
        """Kept decisions ``start:``, with their ages as a last column if ``ages``."""
        n = self.decisions
        rows = self._rows[start:n]
        if not ages:
            return rows
        age = torch.arange(n - 1 - start, -1, -1, dtype=rows.dtype).unsqueeze(1)
        return torch.cat((rows, age), dim=1)

    def _by_recency(self, u: torch.Tensor, first: int) -> None:
        """Columns ``first:`` of ``u`` (uniform in [0, 1)) redrawn by recency: one minus a
        truncated exponential of the age over their span, of half-life ``half_life`` decisions."""
        span = float(self._span_np[-1])
        if not self.half_life or span <= 0 or first >= self.batch_size:
            return
        rate_span = math.log(2.0) / self.half_life * span
        # age / span = -ln(1 - u (1 - e^{-rate span})) / (rate span)
        tail = u[:, first:]
        tail.mul_(-math.expm1(-rate_span)).neg_().log1p_().div_(rate_span).add_(1.0).clamp_(0.0, 1.0 - 1e-12)

    # -- save and restore ------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """The kept decisions (inputs and actions) and the prior marking."""
        n = self.decisions
        return {
            "obs": self._rows[:n, :N_INPUTS].clone(),
            "actions": self._rows[:n, N_INPUTS:].argmax(dim=1),
            "prior": {"decisions": self.prior, "strength": self.strength},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (no ``prior``: a state saved before it existed)."""
        obs, actions = state["obs"], state["actions"]
        n = len(actions)
        self._rows = torch.zeros((0, WIDTH))
        self._grow(max(256, 1 << max(0, n - 1).bit_length()))
        self._rows[:n, :N_INPUTS] = obs
        self._rows[:n, N_INPUTS:] = self._eye[actions.long()]
        self.decisions = n
        prior = state.get("prior") or {}
        self.prior = min(n, int(prior.get("decisions", 0)))
        self.strength = float(prior.get("strength", 0.0))

    def _grow(self, rows: int) -> None:
        old = self._rows
        self._rows = torch.zeros((rows, WIDTH))
        self._rows[: len(old)] = old
        self._rows_np = self._rows.numpy()
