"""How the sparc learner keeps up with a child who changes (``docs/learners.md``).

Functions of a :class:`~app.learner.sparc.SparcLearner`'s state, kept apart from it so each file
stays a size a reader can hold: the change-point test on its surprises, the prior-marking that
``as_prior`` and a detected change share, and the superseding of contradicted prior decisions.
"""

from __future__ import annotations

from typing import Any

import torch

from app.learner.ensemble import N_INPUTS
from app.learner.settings import PriorSettings


def mark_prior(learner: Any, decisions: int, s: PriorSettings) -> None:
    """The first ``decisions`` become prior ones; input statistics shortened; weights shrunk."""
    learner._prior = decisions
    learner._prior_strength = float(s.strength)
    if learner._seen > s.inputs:
        factor = s.inputs / learner._seen
        learner._m2 = [v * factor for v in learner._m2]
        learner._seen = s.inputs
        if learner.config.normalise:
            learner._refresh_inputs()
    p = learner.net.params
    for name in ("w1", "b1", "w2"):
        p[name].mul_(s.shrink)
    p["b2"].mul_(s.shrink * s.shrink)


def watch_for_change(learner: Any, confidence: float) -> None:
    """A run of surprises after a settled spell (``change_surprises`` of them, or
    ``change_confident_surprises`` made at a confidence of at least ``change_confident``): the
    decisions before the run become prior ones, the input statistics short and the weights shrunk."""
    c, now = learner.config, learner.clock
    if c.change_surprises == 0:
        return
    horizon = c.change_window + c.change_gap
    clocks = [t for t in learner._surprise_clocks if now - t < horizon] + [now]
    learner._surprise_clocks = clocks
    confident = [t for t in learner._confident_clocks if now - t < c.change_window]
    learner._confident_clocks = confident = confident + ([now] if confidence >= c.change_confident else [])
    run = [t for t in clocks if now - t < c.change_window]
    settled = len(clocks) - len(run) <= c.change_settled * c.change_gap
    enough = len(run) >= c.change_surprises or 0 < c.change_confident_surprises <= len(confident)
    if not enough or not settled or now - learner._last_change < horizon:
        return
    before = learner.decisions - (now - run[0]) - 1
    if before > learner._prior:
        mark_prior(learner, before, PriorSettings(c.change_strength, c.change_inputs, c.change_shrink))
    restart_watch(learner)
    learner.changes += 1


def restart_watch(learner: Any, *, new_child: bool = False) -> None:
    """Watch afresh from now: after a change, or :meth:`as_prior` (a new child surprises anyway).

    For a new child (``as_prior``) the count of changes starts again: a change the retraining on
    shuffled earlier children happened to detect is not one of the new child's, and the count is
    what the boost, the linear path's and the tree's windows read as "after a detected change"."""
    learner._last_change, learner._surprise_clocks, learner._confident_clocks = learner.clock, [], []
    if new_child:
        learner.changes = 0


def schedule(learner: Any, surprised: bool, due: bool) -> tuple[int, int]:
    """The updates a decision gets: (after a surprise, regular); more of both for the
    ``change_boost`` decisions after a detected change."""
    c = learner.config
    if learner.changes and learner.clock - learner._last_change < c.change_boost:
        return (c.change_boost_surprises if surprised else 0), c.updates_per_step
    return (c.surprise_updates if surprised else 0), (c.updates_per_step if due else 0)


def change_state(learner: Any) -> dict[str, Any]:
    """The change detector's part of ``state_dict``."""
    return {
        "clock": learner.clock,
        "surprises": list(learner._surprise_clocks),
        "confident": list(learner._confident_clocks),
        "last": learner._last_change,
        "count": learner.changes,
        "superseded": learner.superseded,
    }


def load_change_state(learner: Any, change: dict[str, Any]) -> None:
    """Restore :func:`change_state` (missing keys: a learner before any change)."""
    learner.clock = int(change.get("clock", 0))
    learner._surprise_clocks = [int(t) for t in change.get("surprises", [])]
    learner._confident_clocks = [int(t) for t in change.get("confident", [])]
    learner._last_change = int(change.get("last", 0))
    learner.changes = int(change.get("count", 0))
    learner.superseded = int(change.get("superseded", 0))


def supersede(learner: Any, action: int) -> None:
    """Drop the prior decisions near the newest one that chose another action (compacted)."""
    n, p = learner.decisions, min(learner._prior, learner.decisions - 1)
    rows = learner._normalised(learner._replay[:n])
    distance = (rows[:p, :N_INPUTS] - rows[n - 1, :N_INPUTS]).square().sum(dim=1)
    drop = (distance < learner.config.supersede_radius**2) & (learner._replay[:p, N_INPUTS + action] == 0.0)
    dropped = int(drop.sum())
    if dropped == 0:
        return
    keep = torch.ones(n, dtype=torch.bool)
    keep[:p] = ~drop
    learner._replay[: n - dropped] = learner._replay[:n][keep]
    learner._replay[n - dropped : n] = 0.0
    learner._prior -= dropped
    learner.decisions = n - dropped
    learner.superseded += dropped
