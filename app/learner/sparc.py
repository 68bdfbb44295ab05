"""The sparc learner: a small ensemble of MLPs retrained on replayed past decisions.

What it keeps from the paper: three inputs, one output per action, the executed action as the
label of each decision (+1 for it, -1 for the others: here the class of a softmax), and
winner-takes-all. What it adds, each to cut interventions (``docs/learners.md`` measures them):

1. **Replay of past decisions**, as in the method's later work: every decision is kept; every
   update trains on the newest one plus draws from the recent ones and from all of them, so an
   early correction is never forgotten, the last label does not drown the others, and when the
   supervisor's wishes change the recent decisions outvote the old ones.
2. **Adam on cross-entropy**: fast on the sharp boundaries a supervisor's rule draws, and
   cross-entropy keeps pushing each boundary to the middle between the classes.
3. **Standardised inputs** (running mean and deviation of the decisions seen): the states a
   supervised child visits gather near the supervisor's boundaries; this spreads them out.
4. **More updates after a surprise** (the action that ran is not the one it would have proposed).
5. **An ensemble** of ``members`` networks batched with ``torch.baddbmm``, each drawing its own
   minibatches: the proposal is the winner of their mean probabilities, the confidence the
   margin between the two best (low when the members disagree and when each is unsure).
6. **A strong start while new to a child**: a tree (``tree.py``), a logistic model (``linear.py``).

A learner trained on earlier children starts a new one with :meth:`SparcLearner.as_prior`
(``sparc retrain`` saves its models so marked): the decisions so far become *prior* ones, whose
share of each minibatch shrinks as the new child's decisions accumulate; the input statistics
count for a few decisions only; the weights are shrunk (the proposals stay, the confidence
falls) so that they move fast; and surprises are learnt from the new child's decisions only.

It knows nothing of the supervisor's rule or of the child: only that observations are three
numbers. The passes are torch ops under ``torch.no_grad()``, checked against autograd and Adam.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from app.domain import N_ACTIONS, Proposal
from app.learner.adapt import (
    load_change_state,
    mark_prior,
    restart_watch,
    schedule,
    supersede,
    watch_for_change,
)
from app.learner.base import as_input, seeded_generator
from app.learner.ensemble import N_INPUTS, Ensemble
from app.learner.linear import LinearPath, follow, propose
from app.learner.saved import restore, state_of
from app.learner.settings import PriorSettings, SparcConfig
from app.learner.tree import load_tree_state

#: Adam updates right after a decision is forgotten (``SparcLearner.forget``): the best of 0, 8,
#: 32 and 64 in ``bench/assist.py`` (``docs/supervision.md``).
FORGET_UPDATES = 32

__all__ = ["FORGET_UPDATES", "N_INPUTS", "Ensemble", "PriorSettings", "SparcConfig", "SparcLearner"]


def _winner(probs: list[float]) -> tuple[int, float]:
    """The action of the highest probability, and its margin over the second (in [0, 1])."""
    ranked = sorted(probs, reverse=True)
    return max(range(N_ACTIONS), key=probs.__getitem__), min(1.0, max(0.0, ranked[0] - ranked[1]))


class SparcLearner:
    """Propose from the ensemble's mean probabilities; learn with Adam on replayed decisions."""

    name = "sparc"

    def __init__(self, config: SparcConfig | None = None, *, seed: int | None = None) -> None:
        self.config = config or SparcConfig()
        self.seed = seed
        self._generator = seeded_generator(seed)
        self._build()
        self.net.initialise(self.config.init_scale, self._generator)

    def _build(self) -> None:
        c = self.config
        self.net = Ensemble(c.members, c.hidden)
        self.decisions = 0
        self.surprises = 0
        self.clock = 0
        """Decisions learnt from, ever (the replay may have dropped some)."""
        load_change_state(self, {})
        # Every past decision, one row each: the raw input, then the one-hot executed action.
        self._replay = torch.zeros((0, N_INPUTS + N_ACTIONS))
        self._grow(256)
        self._eye = torch.eye(N_ACTIONS)
        # Running input statistics (Welford), as python floats: three values are cheaper there.
        self._seen = 0
        self._mean = [0.0] * N_INPUTS
        self._m2 = [0.0] * N_INPUTS
        # x -> (x - mean) / std as one addcmul over a replay row: offset + row * scale (the
        # one-hot part passes through with offset 0 and scale 1).
        self._offset = torch.zeros(N_INPUTS + N_ACTIONS)
        self._scale = torch.ones(N_INPUTS + N_ACTIONS)
        # numpy views of the same memory, for cheap writes of a few values (plumbing, not maths).
        self._offset_np, self._scale_np = self._offset.numpy(), self._scale.numpy()
        # Views for a bare input (3 values) and for a replay row (6), by width.
        self._affine = {
            N_INPUTS: (self._offset[:N_INPUTS], self._scale[:N_INPUTS]),
            N_INPUTS + N_ACTIONS: (self._offset, self._scale),
        }
        # Minibatch column j draws uniformly from [low[j], low[j] + span[j]): column 0 is the
        # newest decision, the next ones the recent window, the rest every past decision.
        self._low = torch.zeros(c.batch_size, dtype=torch.float64)
        self._span = torch.zeros(c.batch_size, dtype=torch.float64)
        self._low_np, self._span_np = self._low.numpy(), self._span.numpy()
        self._recent_columns = round((c.batch_size - 1) * c.recent_share)
        self._cache: tuple[list[float], int, float] | None = None
        # The first ``_prior`` decisions of the replay came from earlier children (as_prior).
        self._prior = 0
        self._prior_strength = 0.0
        self._only_new = False
        self._linear = LinearPath(c.linear_ridge)
        load_tree_state(self, None)  # no young tree yet, no mistakes scored (tree.py)

    # -- propose ----------------------------------------------------------------------------

    def _mean_probabilities(self, x: torch.Tensor) -> list[float]:
        with torch.no_grad():
            total = torch.softmax(self.net.logits(self._normalised(x)), dim=2).sum(dim=0)
        k = self.config.members
        return [q / k for q in total.tolist()[0]]

    def propose(self, obs: np.ndarray) -> Proposal:
        """The winner of the members' mean probabilities; scores are ``2p - 1``, in [-1, 1].

        The confidence is the margin between the two best mean probabilities: it is low when
        the members disagree as well as when each of them is unsure.
        """
        x = as_input(obs)
        probs = self._mean_probabilities(x)
        action, confidence = _winner(probs)
        # learn() on the same observation then knows at once whether (and how sure) it is surprised.
        self._cache = (x.tolist(), action, confidence)
        probs, action, confidence = propose(self, x, probs, action, confidence)
        return Proposal(action, tuple(2.0 * q - 1.0 for q in probs), confidence)

    # -- learn -------------------------------------------------------------------------------

    def learn(self, obs: np.ndarray, executed_action: int) -> None:
        """Keep the decision, then a few Adam updates on replayed ones (more after a surprise)."""
        extra, regular = self._keep(obs, executed_action)
        with torch.no_grad():
            for i in range(regular + extra):
                # After a surprise, the extra updates learn from the new child's decisions only.
                self._only_new = self._prior > 0 and i >= regular
                self._update()
        self._only_new = False

    def _keep(self, obs: np.ndarray, executed_action: int) -> tuple[int, int]:
        """Keep the decision and watch for a change: the surprise and the regular updates due."""
        action = int(executed_action)
        if not 0 <= action < N_ACTIONS:
            raise ValueError(f"executed_action must be 0..{N_ACTIONS - 1}, got {executed_action!r}")
        x = as_input(obs)
        cached, self._cache = self._cache, None
        if cached is not None and cached[0] == x.tolist():
            predicted, confidence = cached[1], cached[2]
        else:
            predicted, confidence = _winner(self._mean_probabilities(x))
        self._store(x, action)
        self.clock += 1
        due = self.decisions % self.config.update_every == 0  # before supersede moves the count
        if predicted != action:
            self.surprises += 1
            watch_for_change(self, confidence)
            if self.config.supersede_radius > 0 and self._prior:
                supersede(self, action)
        follow(self, predicted, confidence)
        return schedule(self, predicted != action, due)

    # -- a new child -------------------------------------------------------------------------

    @property
    def updates(self) -> int:
        """Adam updates made so far (every member's at once)."""
        return self.net.steps

    @property
    def prior_decisions(self) -> int:
        """How many of the kept decisions are prior ones (0 unless :meth:`as_prior` was called)."""
        return self._prior

    def as_prior(self, settings: PriorSettings | None = None) -> None:
        """Treat everything learnt so far as prior knowledge for a new child.

        Call it once training on earlier children is over (``sparc retrain`` does): the kept
        decisions become prior ones, drawn less and less as the new child's accumulate; the
        input statistics keep their mean and deviation but count for ``settings.inputs``
        decisions; the weights are shrunk (see :class:`PriorSettings`). Proposals do not change;
        the confidence falls. Uses no randomness; part of :meth:`state_dict`.
        """
        s = settings or PriorSettings()
        mark_prior(self, self.decisions, s)
        restart_watch(self, new_child=True)  # a new child surprises anyway; none of its changes seen
        self._cache = None

    # -- forgetting (docs/supervision.md) -----------------------------------------------------

    def forget(self, obs: np.ndarray, executed_action: int, *, relearn: int | None = None) -> bool:
        """Drop the newest kept decision of this child equal to ``(obs, executed_action)``; relearn.

        The decision leaves the replay, so it is never drawn again; then ``relearn`` Adam updates
        (default :data:`FORGET_UPDATES`) on the decisions that remain move the weights away from
        it at once. The input statistics keep the state (it was visited; only its label was wrong).
        The updates draw from the learner's own generator: the same calls give the same learner,
        bit for bit. Returns whether such a decision was kept (prior decisions are never matched).
        """
        action = int(executed_action)
        if not 0 <= action < N_ACTIONS:
            raise ValueError(f"executed_action must be 0..{N_ACTIONS - 1}, got {executed_action!r}")
        n, first = self.decisions, self._prior
        rows = self._replay[first:n]
        match = (rows[:, :N_INPUTS] == as_input(obs)).all(dim=1) & (rows[:, N_INPUTS + action] == 1.0)
        hits = torch.nonzero(match).flatten()
        if hits.numel() == 0:
            return False
        i = first + int(hits[-1])
        self._replay[i : n - 1] = self._replay[i + 1 : n].clone()
        self._replay[n - 1] = 0.0
        self.decisions = n - 1
        updates = FORGET_UPDATES if relearn is None else int(relearn)
        if self.decisions:
            with torch.no_grad():
                for _ in range(updates):
                    self._update()
        return True

    def standardise(self, states: np.ndarray) -> np.ndarray:
        """States ``(n, 3)`` standardised by the running input statistics, as the network sees them."""
        x = np.asarray(states, dtype=np.float64).reshape(-1, N_INPUTS)
        if not self.config.normalise:
            return x
        scale = self._scale_np[:N_INPUTS].astype(np.float64)
        return x * scale + self._offset_np[:N_INPUTS].astype(np.float64)

    def _grow(self, rows: int) -> None:
        old = self._replay
        self._replay = torch.zeros((rows, N_INPUTS + N_ACTIONS))
        self._replay[: len(old)] = old
        self._replay_np = self._replay.numpy()

    def _store(self, x: torch.Tensor, action: int) -> None:
        n = self.decisions
        if n == len(self._replay):  # grow by doubling: every past decision is kept
            self._grow(2 * n)
        values = x.tolist()
        row = self._replay_np[n]
        row[:N_INPUTS] = values
        row[N_INPUTS + action] = 1.0
        self.decisions = n + 1
        if self.config.normalise:
            self._seen += 1
            for i, value in enumerate(values):
                delta = value - self._mean[i]
                self._mean[i] += delta / self._seen
                self._m2[i] += delta * (value - self._mean[i])
            self._refresh_inputs()

    def _refresh_inputs(self) -> None:
        floor, n = self.config.std_floor, self._seen
        for i in range(N_INPUTS):
            scale = 1.0 / max(floor, math.sqrt(self._m2[i] / n))
            self._scale_np[i] = scale
            self._offset_np[i] = -self._mean[i] * scale

    def _normalised(self, x: torch.Tensor) -> torch.Tensor:
        """Standardised inputs: ``x`` is ``(..., 3)`` or replay rows ``(..., 6)``."""
        if not self.config.normalise:
            return x
        offset, scale = self._affine[x.shape[-1]]
        return torch.addcmul(offset, x, scale)

    def _minibatch(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Per member: the newest decision, draws from the recent ones and from all (all, while few)."""
        n, k, b = self.decisions, self.config.members, self.config.batch_size
        if self._prior and n > self._prior:
            rows = self._prior_minibatch()
        elif n <= b:
            rows = self._replay[:n].expand(k, n, -1)
        else:
            r = self._recent_columns
            recent_low = max(0, n - 1 - self.config.recent_window)
            self._low_np[0], self._span_np[0] = n - 1, 0.0
            self._low_np[1 : r + 1], self._span_np[1 : r + 1] = recent_low, n - 1 - recent_low
            self._low_np[r + 1 :], self._span_np[r + 1 :] = 0.0, n - 1
            u = torch.rand((k, b), generator=self._generator, dtype=torch.float64)
            index = torch.addcmul(self._low, u, self._span).long()  # floor: values are >= 0
            rows = torch.index_select(self._replay, 0, index.view(-1)).view(k, b, -1)
        rows = self._normalised(rows)
        return rows[..., :N_INPUTS], rows[..., N_INPUTS:]

    def _prior_minibatch(self) -> torch.Tensor:
        """Per member: the newest decision, then prior ones (a shrinking share), then the new
        child's: from its recent ones and from all of them, shared as usual. With a prior
        strength of 0 (after a detected change) and no more than ``batch_size`` new decisions:
        every new one, once, as a fresh learner's minibatch is (``docs/learners.md``)."""
        n, k, b, p = self.decisions, self.config.members, self.config.batch_size, self._prior
        new = n - p
        if self._prior_strength == 0.0 and new <= b:  # no prior one is drawn: as a fresh learner
            return self._replay[p:n].expand(k, new, -1)
        strength = 0.0 if self._only_new else self._prior_strength
        q = round((b - 1) * strength / (strength + new)) if p else 0
        r = round((b - 1 - q) * self.config.recent_share)
        recent_low = max(p, n - 1 - self.config.recent_window)
        self._low_np[0], self._span_np[0] = n - 1, 0.0
        self._low_np[1 : q + 1], self._span_np[1 : q + 1] = 0.0, p
        self._low_np[q + 1 : q + 1 + r], self._span_np[q + 1 : q + 1 + r] = recent_low, n - 1 - recent_low
        self._low_np[q + 1 + r :], self._span_np[q + 1 + r :] = p, new
        u = torch.rand((k, b), generator=self._generator, dtype=torch.float64)
        index = torch.addcmul(self._low, u, self._span).long()
        return torch.index_select(self._replay, 0, index.view(-1)).view(k, b, -1)

    def _update(self) -> None:
        """One Adam step (PyTorch's formulation, no weight decay) on every member at once."""
        c = self.config
        x, onehot = self._minibatch()
        self.net.backward(x, onehot)
        self.net.adam_step(c.learning_rate, c.beta1, c.beta2, c.eps)

    # -- save and restore --------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Weights, Adam's moments and step count, every past decision, input statistics, RNG
        """
        return state_of(self)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned; later proposals and updates are bit-identical."""
        restore(self, state)
