"""The sparc learner's settings: its config, and how it treats prior knowledge (``docs/learners.md``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, slots=True)
class PriorSettings:
    """How :meth:`SparcLearner.as_prior` treats what was learnt on earlier children.

    Measured in ``docs/learners.md`` ("Starting from earlier children"); not in
    :class:`SparcConfig`, so a learner's config (and a from-scratch learner) is untouched.
    """

    strength: float = 20.0
    """Prior decisions make up ``strength / (strength + new)`` of each regular minibatch, where
    ``new`` counts the new child's decisions: most of it at first, a few percent after 500."""
    inputs: int = 10
    """The input statistics count for at most this many decisions (their mean and deviation are
    kept), so that they follow the new child's states within a few dozen steps."""
    shrink: float = 0.3
    """Weights of both layers and the hidden biases are multiplied by this, the output biases by
    its square: every logit is scaled by ``shrink ** 2``, so the proposals are unchanged and the
    confidence falls, and the boundaries move as fast as a fresh network's."""

    def __post_init__(self) -> None:
        _check("strength", self.strength, float, lambda v: v >= 0, "a non-negative number")
        _check("inputs", self.inputs, int, lambda v: v > 0, "a positive integer")
        _check("shrink", self.shrink, float, lambda v: 0 < v <= 1, "a number in (0, 1]")


# ---------------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SparcConfig:
    """The sparc learner's knobs; the defaults are the ones measured in ``docs/learners.md``."""

    hidden: int = 32
    """Hidden (ReLU) nodes of each member; the paper's nine are few for sharp boundaries."""
    members: int = 5
    """Networks in the ensemble; their disagreement lowers the confidence."""
    learning_rate: float = 0.01
    """Adam's step size."""
    batch_size: int = 128
    """Samples per member per update: the newest decision plus draws from past ones (all of
    them, once each, while there are no more than this)."""
    recent_share: float = 0.5
    """Share of each minibatch drawn from the last ``recent_window`` decisions, the rest from all
    of them. Where the supervisor now wants something else than before (a new child, a change
    of mind), the recent decisions outvote the old ones instead of being drowned by them."""
    recent_window: int = 200
    """How many of the last decisions count as recent."""
    updates_per_step: int = 1
    """Adam updates per regular update round."""
    update_every: int = 2
    """A regular round every ``update_every`` decisions (surprises are learnt from at once)."""
    surprise_updates: int = 8
    """Extra updates, at once, when the executed action is not the one the learner proposed."""
    normalise: bool = True
    """Standardise each input by the running mean and standard deviation (Welford) of all the
    decisions seen, so the region where the child's states gather spans the inputs' range."""
    std_floor: float = 0.02
    """Smallest standard deviation used to standardise (an input that barely moves is not blown up)."""
    init_scale: float = 1.0
    """Weights and biases start uniform in ``±init_scale / sqrt(fan_in)`` (PyTorch's default)."""
    change_surprises: int = 4
    """A change is detected when this many surprises fall within ``change_window`` decisions
    (0: never): the supervisor's rule is no longer what was learnt. The decisions before the
    window then become *prior* ones, as after :meth:`~app.learner.sparc.SparcLearner.as_prior`
    (a share of each minibatch that shrinks as new decisions accumulate)."""
    change_confident_surprises: int = 2
    """A change is also detected when this many of the surprises in the window came at a
    confidence of at least ``change_confident`` (0: only ``change_surprises`` counts). On a child
    who does not change, surprises come where the learner is unsure (near a boundary); after a
    change, where it was sure: this sees a change 2–3 decisions sooner, with no more false alarms."""
    change_confident: float = 0.99
    """The confidence from which a surprise counts for ``change_confident_surprises``."""
    change_window: int = 10
    """The window of decisions in which ``change_surprises`` surprises signal a change."""
    change_gap: int = 150
    """A change is detected only after a settled spell: over the ``change_gap`` decisions before
    the window, at most ``change_settled`` of them surprised the learner (and at least this many
    decisions after the start, the last change or :meth:`as_prior`: a new child surprises anyway).
    Retraining on the shuffled decisions of several children seldom settles, so it seldom fires
    there, and :meth:`as_prior` starts the count of changes again for the new child."""
    change_settled: float = 0.06
    """The largest share of surprises in the settled spell before a change."""
    change_strength: float = 0.0
    """The prior strength given to the decisions before a detected change (``PriorSettings``)."""
    change_inputs: int = 1
    """After a detected change the input statistics count for this many decisions (``PriorSettings``)."""
    change_shrink: float = 0.3
    """After a detected change the weights are shrunk by this (``PriorSettings``)."""
    change_boost: int = 500
    """For this many decisions after a detected change, a regular round after every decision
    (not every ``update_every``) and ``change_boost_surprises`` updates after a surprise."""
    change_boost_surprises: int = 32
    """Updates after a surprise during the ``change_boost`` (``surprise_updates`` otherwise)."""
    supersede_radius: float = 0.0
    """When the executed action surprises the learner, the prior decisions within this distance
    of it (in standardised inputs) that chose another action leave the replay: the new child's
    decision supersedes the earlier children's where they disagree, the rest is kept (0: never)."""
    linear_decisions: int = 300
    """For this many of a child's first decisions (from the start or :meth:`as_prior`; after a
    detected change ``change_linear_decisions``) a logistic model fitted on them proposes beside
    the networks, and the more confident of the two wins where they disagree
    (``app/learner/linear.py``; 0: never)."""
    change_linear_decisions: int = 50
    """``linear_decisions`` after a detected change (0: the networks alone): the networks keep the
    old child's structure, shrunk, and learn the new decisions as a fresh learner would, so the
    linear model helps for less long than on a new child (``docs/learners.md``)."""
    linear_ridge: float = 1e-4
    """The ridge penalty of that logistic model (on every weight, the inputs scaled to ±5)."""
    tree_decisions: int = 300
    """For this many of a child's first decisions (counted as ``linear_decisions``) a
    classification tree grown on them proposes ahead of the linear path and the networks, while
    it has made at most ``tree.SLACK`` more mistakes on the child than they (``app/learner/tree.py``;
    0: never, also after a change)."""
    change_tree_decisions: int = 500
    """``tree_decisions`` after a detected change: the tree's hand-over to the networks at 300
    decisions cost 3–3.6 interventions in the 200 after it (``docs/learners.md``, fourth round)."""
    change_tree_keep: int = 500
    """After a detected change a second tree, grown on the new decisions and on up to this many
    of the decisions before the change that none of them contradicts, competes with the tree of
    the new decisions alone: it proposes while it has made fewer mistakes since the change (0: no
    such tree; ``docs/learners.md``, the fourth round)."""
    change_tree_radius: float = 0.1
    """An old decision is contradicted by a new one of another action within this distance on
    every input (raw inputs), for ``change_tree_keep``."""
    beta1: float = 0.9
    """Adam's first-moment decay."""
    beta2: float = 0.999
    """Adam's second-moment decay."""
    eps: float = 1e-8
    """Adam's denominator floor."""

    def __post_init__(self) -> None:
        for name in ("hidden", "members", "batch_size", "updates_per_step", "update_every", "recent_window"):
            _check(name, getattr(self, name), int, lambda v: v > 0, "a positive integer")
        _check("surprise_updates", self.surprise_updates, int, lambda v: v >= 0, "a non-negative integer")
        for name in (
            "change_surprises",
            "change_gap",
            "change_boost",
            "change_boost_surprises",
            "change_confident_surprises",
            "linear_decisions",
            "tree_decisions",
            "change_tree_decisions",
            "change_tree_keep",
            "change_linear_decisions",
        ):
            _check(name, getattr(self, name), int, lambda v: v >= 0, "a non-negative integer")
        _check("change_window", self.change_window, int, lambda v: v > 0, "a positive integer")
        _check("change_confident", self.change_confident, float, lambda v: 0 <= v <= 1, "a number in [0, 1]")
        _check("change_settled", self.change_settled, float, lambda v: 0 <= v <= 1, "a number in [0, 1]")
        _check("change_strength", self.change_strength, float, lambda v: v >= 0, "a non-negative number")
        for name in ("change_tree_radius", "supersede_radius"):
            _check(name, getattr(self, name), float, lambda v: v >= 0, "a non-negative number")
        _check("change_inputs", self.change_inputs, int, lambda v: v > 0, "a positive integer")
        _check("change_shrink", self.change_shrink, float, lambda v: 0 < v <= 1, "a number in (0, 1]")
        for name in ("learning_rate", "init_scale", "eps", "std_floor", "linear_ridge"):
            _check(name, getattr(self, name), float, lambda v: v > 0, "a positive number")
        _check("recent_share", self.recent_share, float, lambda v: 0 <= v <= 1, "a number in [0, 1]")
        for name in ("beta1", "beta2"):
            _check(name, getattr(self, name), float, lambda v: 0 <= v < 1, "a number in [0, 1)")
        if not isinstance(self.normalise, bool):
            raise ValueError(f"normalise must be true or false, got {self.normalise!r}")


def _check(name: str, value: Any, kind: type, ok: Any, what: str) -> None:
    numeric = (int, float) if kind is float else (int,)
    if isinstance(value, bool) or not isinstance(value, numeric) or not ok(value):
        raise ValueError(f"{name} must be {what}, got {value!r}")


# ---------------------------------------------------------------------------------------------
# The ensemble: every member's parameters live in one flat tensor (one Adam update for all)
