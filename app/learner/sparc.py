"""The sparc learner: a small ensemble of MLPs retrained on replayed past decisions.

What it keeps from the paper: three inputs, one output per action, the executed action as the
label of each decision (+1 for it, -1 for the others: here the class of a softmax), and
winner-takes-all. What it adds, each to cut interventions (``docs/learners.md`` measures them),
each a part with its own file and tests:

1. **The replay** (:class:`~app.learner.replay.Replay`): every decision is kept; every update
   trains on the newest one plus draws from the recent ones and from all of them (by recency
   with a half-life), so an early correction is never forgotten and, when the supervisor's wishes
   change, the recent decisions outvote the old ones.
2. **The networks** (:class:`~app.learner.ensemble.Ensemble`): ``members`` MLPs batched with
   ``torch.baddbmm``, Adam on cross-entropy; the proposal is the winner of their mean
   probabilities, the confidence the margin between the two best.
3. **The input standardiser** (:class:`~app.learner.inputs.Standardiser`).
4. **The schedule**: a regular update every ``update_every`` decisions, more after a surprise
   (the action that ran is not the one proposed), in proportion to how sure the proposal was.
5. **The change detector** (:class:`~app.learner.change.ChangeDetector`): after a detected change
   the decisions before it become *prior* ones, as after :meth:`SparcLearner.as_prior`.
6. **The experts** beside the networks while the learner is new to a child: a tree
   (:class:`~app.learner.tree.TreeExpert`) and a logistic model
   (:class:`~app.learner.linear.LinearPath`); :meth:`SparcLearner.propose` says who proposes.
7. **The drift detector** (:class:`~app.learner.drift.DriftDetector`): while the rate of
   overrides stays up once the child is learnt (a slow drift), the networks get a fourth input,
   each decision's age (``age_input``), so the old decisions are explained by their age instead
   of outvoting the new ones; proposals are made at age 0.

Where the learner is with its child is a :class:`Phase`, computed once per decision.

It knows nothing of the supervisor's rule or of the child: only that observations are three
numbers. The passes are public torch ops under ``torch.no_grad()``, checked against autograd
and ``torch.optim.Adam``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import StrEnum
from typing import Any

import numpy as np
import torch

from app.domain import N_ACTIONS, Proposal
from app.learner.base import as_input, seeded_generator
from app.learner.change import ChangeDetector
from app.learner.drift import DriftDetector
from app.learner.ensemble import Ensemble
from app.learner.inputs import N_INPUTS, Standardiser
from app.learner.linear import LinearPath, combine, combined_action
from app.learner.replay import WIDTH, Replay
from app.learner.settings import SparcConfig
from app.learner.tree import TreeExpert, Window, tree_proposal

__all__ = ["N_INPUTS", "Ensemble", "Phase", "PhaseKind", "SparcConfig", "SparcLearner"]


class PhaseKind(StrEnum):
    """Where the learner is with its child."""

    NEW = "new"
    """The child's first decisions (from the start or :meth:`SparcLearner.as_prior`)."""
    AFTER_CHANGE = "after change"
    """Since a detected change."""


@dataclass(frozen=True, slots=True)
class Phase:
    """Where the learner is with its child, and what that means for its experts and updates."""

    kind: PhaseKind
    first: int
    """The child's first decision in the replay (the prior ones come before)."""
    decisions: int
    """Decisions kept."""
    clock: int
    """Decisions learnt from, ever."""
    boost: bool
    """Within ``boost`` decisions of a detected change: more updates."""
    linear_decisions: int
    """For how many of the child's first decisions the linear expert proposes."""
    tree: Window
    """What the tree expert needs to know."""

    @property
    def since(self) -> int:
        """Decisions of this child kept."""
        return self.decisions - self.first


def _winner(probs: list[float]) -> tuple[int, float]:
    """The action of the highest probability, and its margin over the second (in [0, 1])."""
    ranked = sorted(probs, reverse=True)
    return max(range(N_ACTIONS), key=probs.__getitem__), min(1.0, max(0.0, ranked[0] - ranked[1]))


@dataclass(slots=True)
class _Guess:
    """The networks' proposal for one input, and what was proposed (``learn`` on the same input
    then knows at once whether, and how sure, it was surprised, and whether it was overridden)."""

    values: list[float]
    action: int
    confidence: float
    proposed: int = -1
    """The action proposed (by whoever proposed: the experts or the networks)."""


class SparcLearner:
    """Propose from the experts and the networks; learn with Adam on replayed decisions."""

    name = "sparc"

    def __init__(self, config: SparcConfig | None = None, *, seed: int | None = None) -> None:
        self.config = config or SparcConfig()
        self.seed = seed
        self._generator = seeded_generator(seed)
        self._build()
        self.net.initialise(self.config.init_scale, self._generator)

    def _build(self) -> None:
        c = self.config
        self.net = Ensemble(c.members, c.hidden, N_INPUTS + (1 if c.age_input else 0))
        self.replay = Replay(
            members=c.members,
            batch_size=c.batch_size,
            recent_share=c.recent_share,
            recent_window=c.recent_window,
            half_life=0,  # set per decision: only while the child moves (``moving_rate``)
        )
        self.inputs = Standardiser(enabled=c.normalise, floor=c.std_floor)
        self.detector = ChangeDetector(
            surprises=c.change_surprises,
            confident_surprises=c.change_confident_surprises,
            confident=c.change_confident,
            window=c.change_window,
            gap=c.change_gap,
            settled=c.change_settled,
        )
        self.drift = DriftDetector(
            on=c.drift_on, off=c.drift_off, window=c.drift_window, warmup=c.drift_warmup
        )
        self.linear = LinearPath(c.linear_ridge, iterations=c.linear_iterations)
        self.tree = TreeExpert(
            self.replay,
            keep=c.change_tree_keep,
            radius=c.change_tree_radius,
            slack=c.tree_slack,
            regrow_every=c.tree_regrow_every,
            max_depth=c.tree_max_depth,
        )
        self.surprises = 0
        self.superseded = 0
        """Prior decisions dropped by ``supersede_radius``."""
        self.clock = 0
        """Decisions learnt from, ever (the replay may have dropped some)."""
        self.surprise_rate = 0.0
        """The share of recent decisions that surprised the networks (an exponential average over
        about ``rate_window`` decisions): where it is high the child is seen through noise, or
        moves, and the schedule and the replay say so."""
        self._guess: _Guess | None = None

    # -- where the learner is ----------------------------------------------------------------

    def phase(self) -> Phase:
        """Where the learner is with its child now."""
        c, r = self.config, self.replay
        since = self.detector.since_change(self.clock)
        after = since is not None
        tree_length = c.change_tree_decisions if after and c.tree_decisions else c.tree_decisions
        window = Window(
            r.prior, r.decisions, self.clock, tree_length, bool(after and c.change_tree_keep and r.prior)
        )
        return Phase(
            PhaseKind.AFTER_CHANGE if after else PhaseKind.NEW,
            r.prior,
            r.decisions,
            self.clock,
            since is not None and since < c.boost,
            c.change_linear_decisions if after else c.linear_decisions,
            window,
        )

    # -- propose ----------------------------------------------------------------------------

    def _mean_probabilities(self, x: torch.Tensor) -> list[float]:
        with torch.no_grad():  # with an age input: the present, age 0 (as if it were absent)
            total = torch.softmax(self.net.logits(self.inputs(x)), dim=2).sum(dim=0)
        k = self.config.members
        return [q / k for q in total.tolist()[0]]

    def propose(self, obs: np.ndarray) -> Proposal:
        """The proposal of whoever proposes now; scores are ``2p - 1``, in [-1, 1].

        Who proposes: while new to the child, the tree while it leads (:meth:`TreeExpert.leads`);
        else, within ``linear_decisions`` of the child's start, the more confident of the linear
        expert and the networks where they disagree; else the networks. The networks' confidence
        is the margin between their two best mean probabilities: low when the members disagree
        as well as when each of them is unsure.
        """
        x = as_input(obs)
        net = self._mean_probabilities(x)
        action, confidence = _winner(net)
        guess = _Guess(x.tolist(), action, confidence)
        probs, action, confidence = self._choose(self.phase(), x.numpy(), net, action, confidence)
        guess.proposed = action
        self._guess = guess
        return Proposal(action, tuple(2.0 * q - 1.0 for q in probs), confidence)

    def _choose(
        self, phase: Phase, x: np.ndarray, net: list[float], action: int, confidence: float
    ) -> tuple[list[float], int, float]:
        """Who proposes (see :meth:`propose`): probabilities, action and confidence."""
        tree = self.tree.current(phase.tree)
        if tree is not None and self.tree.leads(phase.first):
            return tree_proposal(tree, x)
        if phase.since >= phase.linear_decisions or self.linear.start != phase.first:
            return net, action, confidence  # too late, or not yet fitted on this child
        return combine(net, action, confidence, self.linear.probabilities(x))

    # -- learn -------------------------------------------------------------------------------

    def learn(self, obs: np.ndarray, executed_action: int) -> None:
        """Keep the decision, then a few Adam updates on replayed ones (more after a surprise)."""
        extra, regular = self._keep(obs, executed_action)
        with torch.no_grad():
            for _ in range(regular):
                self._update()
            for _ in range(extra):  # after a surprise: from the new child's decisions only
                self._update(only_new=True)

    def _keep(self, obs: np.ndarray, executed_action: int) -> tuple[int, int]:
        """Keep the decision and watch for a change: the surprise and the regular updates due."""
        action = int(executed_action)
        if not 0 <= action < N_ACTIONS:
            raise ValueError(f"executed_action must be 0..{N_ACTIONS - 1}, got {executed_action!r}")
        x = as_input(obs)
        values = x.tolist()
        guess, self._guess = self._guess, None
        if guess is not None and guess.values == values:
            predicted, confidence, proposed = guess.action, guess.confidence, guess.proposed
        else:  # learnt without a proposal (a retraining): no override to count
            predicted, confidence = _winner(self._mean_probabilities(x))
            proposed = None
        self.replay.add(values, action)
        self.inputs.add(values)
        self.clock += 1
        c = self.config
        due = self.replay.decisions % c.update_every == 0  # before supersede moves the count
        surprised = predicted != action
        self.surprise_rate += (float(surprised) - self.surprise_rate) / c.rate_window
        if proposed is not None:
            self.drift.update(proposed != action)  # the supervisor overrode the proposal
        self.replay.half_life = c.half_life if self.surprise_rate > c.moving_rate else 0
        if surprised:
            self.surprises += 1
            if self.detector.update(self.clock, confidence):
                self._changed()
            if c.supersede_radius > 0 and self.replay.prior:
                self.superseded += self.replay.supersede(c.supersede_radius, self.inputs)
        phase = self.phase()
        self._follow(phase, predicted, confidence)
        if phase.boost:
            return (c.boost_surprise_updates if surprised else 0), 1
        extra = c.surprise_updates
        if self.surprise_rate > c.noisy_rate and confidence < c.change_confident:
            extra = 0  # surprises are frequent and this one came where the networks were unsure: noise
        return (extra if surprised else 0), int(due)

    def _changed(self) -> None:
        """A detected change: the decisions before the run of surprises become prior ones (not
        drawn), the input statistics short and the weights shrunk."""
        c = self.config
        before = self.replay.decisions - (self.clock - self.detector.run_start) - 1
        self.drift.restart()
        if before > self.replay.prior:
            self._mark_prior(before, 0.0, c.change_inputs)

    def _follow(self, phase: Phase, net_action: int, net_confidence: float) -> None:
        """After a new decision: score the tree against the rest on it, then refit the linear
        expert, while they are in play. ``net_*``: the networks' proposal for it."""
        since, window, young = phase.since, phase.linear_decisions, phase.tree.length
        if since <= 0 or (since > young and since >= window):
            return
        first, n = phase.first, phase.decisions
        newest = self.replay.rows(n - 1, n)[0]
        wanted = int(newest[N_INPUTS:].argmax())
        fitted = self.linear.start == first
        linear = self.linear.probabilities(newest[:N_INPUTS]) if fitted else None
        if since <= young:  # the tree was in play for this decision
            other = net_action
            if linear is not None and since <= window:
                other = combined_action(net_action, net_confidence, linear)
            self.tree.score(phase.tree, newest[:N_INPUTS], wanted, other)
        if since >= window:
            return  # too late for the linear expert
        if linear is not None and int(linear.argmax()) == wanted and since % self.config.linear_refit_every:
            return  # it was right and the fit moves little: refit on a mistake or now and then
        self.linear.fit(self.replay.states(first, n), self.replay.actions(first, n), first)

    def _update(self, *, only_new: bool = False) -> None:
        """One Adam step (PyTorch's formulation, no weight decay) on every member at once."""
        c = self.config
        if not (c.age_input and self.drift.drift_detected):  # no age: every decision "now", 0
            rows = self.inputs(self.replay.minibatch(self._generator, only_new=only_new))
            self.net.backward(rows[..., :N_INPUTS], rows[..., N_INPUTS:])
        else:
            drawn = self.replay.minibatch(self._generator, only_new=only_new, ages=True)
            rows = self.inputs(drawn[..., :WIDTH])
            x = torch.cat((rows[..., :N_INPUTS], drawn[..., WIDTH:] / -c.age_input), dim=2)
            self.net.backward(x, rows[..., N_INPUTS:])
        self.net.adam_step(c.learning_rate, c.beta1, c.beta2, c.eps)

    # -- a new child -------------------------------------------------------------------------

    @property
    def decisions(self) -> int:
        """Decisions kept (prior ones included)."""
        return self.replay.decisions

    @property
    def updates(self) -> int:
        """Adam updates made so far (every member's at once)."""
        return self.net.steps

    @property
    def changes(self) -> int:
        """Changes of the child detected (since the start or :meth:`as_prior`)."""
        return self.detector.changes

    @property
    def prior_decisions(self) -> int:
        """How many of the kept decisions are prior ones (0 unless :meth:`as_prior` was called
        or a change was detected)."""
        return self.replay.prior

    def as_prior(self) -> None:
        """Treat everything learnt so far as prior knowledge for a new child.

        Call it once training on earlier children is over (``sparc retrain`` does): the kept
        decisions become prior ones, drawn less and less as the new child's accumulate
        (``prior_strength``); the input statistics keep their mean and deviation but count for
        ``prior_inputs`` decisions; the weights are shrunk (``shrink``); the surprise rate starts
        again (retraining on shuffled earlier children surprises often: that is not the new
        child's noise). Proposals do not change; the confidence falls. Uses no randomness; part
        of :meth:`state_dict`.
        """
        c = self.config
        self._mark_prior(self.replay.decisions, c.prior_strength, c.prior_inputs)
        self.detector.restart(self.clock, new_child=True)  # a new child surprises anyway
        self.drift.restart()
        self.surprise_rate = 0.0  # none of the new child's surprises seen yet
        self.replay.half_life = 0
        self._guess = None

    def _mark_prior(self, decisions: int, strength: float, inputs: int) -> None:
        self.replay.mark_prior(decisions, strength)
        self.inputs.shorten(inputs)
        self.net.shrink(self.config.shrink)

    # -- forgetting (docs/supervision.md) -----------------------------------------------------

    def forget(self, obs: np.ndarray, executed_action: int, *, relearn: int | None = None) -> bool:
        """Drop the newest kept decision of this child equal to ``(obs, executed_action)``; relearn.

        The decision leaves the replay, so it is never drawn again; then ``relearn`` Adam updates
        (default ``forget_updates``) on the decisions that remain move the weights away from it
        at once. The input statistics keep the state (it was visited; only its label was wrong).
        The updates draw from the learner's own generator: the same calls give the same learner,
        bit for bit. Returns whether such a decision was kept (prior decisions are never matched).
        """
        action = int(executed_action)
        if not 0 <= action < N_ACTIONS:
            raise ValueError(f"executed_action must be 0..{N_ACTIONS - 1}, got {executed_action!r}")
        if not self.replay.forget(as_input(obs), action):
            return False
        updates = self.config.forget_updates if relearn is None else int(relearn)
        if self.replay.decisions:
            with torch.no_grad():
                for _ in range(updates):
                    self._update()
        return True

    def standardise(self, states: np.ndarray) -> np.ndarray:
        """States ``(n, 3)`` standardised by the running input statistics, as the network sees them."""
        return self.inputs.standardise(states)

    # -- save and restore --------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Weights, Adam's moments and step count, every past decision, input statistics, RNG,
        and each part's state."""
        replay = self.replay.state_dict()
        return {
            "name": self.name,
            "config": asdict(self.config),
            "seed": self.seed,
            "params": self.net.flat.clone(),
            "adam": {"m": self.net.m.clone(), "v": self.net.v.clone(), "step": self.net.steps},
            "replay": {"obs": replay["obs"], "actions": replay["actions"]},
            "inputs": self.inputs.state_dict(),
            "surprises": self.surprises,
            "surprise_rate": self.surprise_rate,
            "change": {"clock": self.clock, "superseded": self.superseded, **self.detector.state_dict()},
            "generator": self._generator.get_state(),
            "prior": replay["prior"],
            "linear": self.linear.state_dict(),
            "drift": self.drift.state_dict(),
            "tree": self.tree.state_dict(self.phase().tree.keeps_old),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned (or an earlier version's); later proposals
        and updates are bit-identical."""
        if state.get("name") != self.name:
            raise ValueError(f"not a {self.name} learner's state: {state.get('name')!r}")
        self.config = SparcConfig.from_saved(state["config"])
        self.seed = state["seed"]
        self._build()
        self.net.flat.copy_(state["params"])
        self.net.m.copy_(state["adam"]["m"])
        self.net.v.copy_(state["adam"]["v"])
        self.net.steps = int(state["adam"]["step"])
        self.replay.load_state_dict({**state["replay"], "prior": state.get("prior")})
        # The input statistics are those of every decision seen, kept even if the replay was cut.
        self.inputs.load_state_dict(state["inputs"])
        self.surprises = int(state["surprises"])
        self.surprise_rate = float(state.get("surprise_rate", 0.0))  # absent: saved before it
        c = self.config
        self.replay.half_life = c.half_life if self.surprise_rate > c.moving_rate else 0
        change = state.get("change") or {"clock": self.replay.decisions}  # absent: saved before
        self.clock = int(change.get("clock", 0))
        self.superseded = int(change.get("superseded", 0))
        self.detector.load_state_dict(change)
        self._generator.set_state(state["generator"])
        self.linear.load_state_dict(state.get("linear"))
        self.drift.load_state_dict(state.get("drift"))  # absent: saved before the detector
        # absent: saved before the tree, regrown when due
        self.tree.load_state_dict(state.get("tree"), self.clock - self.replay.decisions)
