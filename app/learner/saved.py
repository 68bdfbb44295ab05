"""The sparc learner's saved state: what ``state_dict`` writes and ``load_state_dict`` reads.

Functions of a :class:`~app.learner.sparc.SparcLearner`'s state, kept apart from it so each file
stays a size a reader can hold (as ``adapt.py``, ``linear.py`` and ``tree.py`` are). A restored
learner proposes and updates bit for bit as the one saved.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from app.learner.adapt import change_state, load_change_state
from app.learner.ensemble import N_INPUTS
from app.learner.settings import SparcConfig
from app.learner.tree import load_tree_state, tree_state


def state_of(learner: Any) -> dict[str, Any]:
    """Weights, Adam's moments and step count, every past decision, input statistics, RNG."""
    n = learner.decisions
    return {
        "name": learner.name,
        "config": asdict(learner.config),
        "seed": learner.seed,
        "params": learner.net.flat.clone(),
        "adam": {"m": learner.net.m.clone(), "v": learner.net.v.clone(), "step": learner.net.steps},
        "replay": {
            "obs": learner._replay[:n, :N_INPUTS].clone(),
            "actions": learner._replay[:n, N_INPUTS:].argmax(dim=1),
        },
        "inputs": {"count": learner._seen, "mean": list(learner._mean), "m2": list(learner._m2)},
        "surprises": learner.surprises,
        "change": change_state(learner),
        "generator": learner._generator.get_state(),
        "prior": {"decisions": learner._prior, "strength": learner._prior_strength},
        "linear": learner._linear.state_dict(),
        "tree": tree_state(learner),
    }


def restore(learner: Any, state: dict[str, Any]) -> None:
    """Restore what :func:`state_of` returned."""
    if state.get("name") != learner.name:
        raise ValueError(f"not a {learner.name} learner's state: {state.get('name')!r}")
    learner.config = SparcConfig(**state["config"])
    learner.seed = state["seed"]
    learner._build()
    learner.net.flat.copy_(state["params"])
    learner.net.m.copy_(state["adam"]["m"])
    learner.net.v.copy_(state["adam"]["v"])
    learner.net.steps = int(state["adam"]["step"])
    obs, actions = state["replay"]["obs"], state["replay"]["actions"]
    n = len(actions)
    learner._grow(max(256, 1 << max(0, n - 1).bit_length()))
    learner._replay[:n, :N_INPUTS] = obs
    learner._replay[:n, N_INPUTS:] = learner._eye[actions.long()]
    learner.decisions = n
    # The input statistics are those of every decision seen, kept even if the replay was cut.
    learner._seen = int(state["inputs"]["count"])
    learner._mean = [float(v) for v in state["inputs"]["mean"]]
    learner._m2 = [float(v) for v in state["inputs"]["m2"]]
    if learner.config.normalise and learner._seen:
        learner._refresh_inputs()
    learner.surprises = int(state["surprises"])
    load_change_state(learner, state.get("change") or {"clock": n})  # absent: saved before
    learner._generator.set_state(state["generator"])
    prior = state.get("prior") or {}  # absent from states saved before as_prior existed
    learner._prior = min(n, int(prior.get("decisions", 0)))
    learner._prior_strength = float(prior.get("strength", 0.0))
    learner._linear.load_state_dict(state.get("linear"))
    load_tree_state(learner, state.get("tree"))  # absent: saved before the tree, regrown when due
