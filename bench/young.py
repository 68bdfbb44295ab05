"""What a young ``sparc`` learner costs per decision, with and without its tree and linear path,
and how much of it a live decision waits for.

    .venv/bin/python -m bench.young [--steps 75] [--seeds 6]

The live load's sessions are young (60-75 decisions each): one headless session per seed through
``Interaction.step`` on the ``high`` child with the scripted supervisor, ``process_time`` per
decision over its first ``--steps`` decisions: the default learner (its tree proposes), the linear
path instead (``tree_decisions=0``), and the networks alone.

Then the live schedule (deferred rounds): per decision, the thread's CPU on the critical path (the
decision and the next proposal, as ``LiveSession.execute`` runs them) and after it (``settle``),
for the learner as it is (while the tree proposes, the surprise updates and the linear path's
refit wait too) and as it was (:class:`InsideDecision`: they ran inside the decision).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from app.engine import Interaction
from app.learner import make_learner
from app.learner.base import configure_torch
from app.learner.linear import refit
from app.learner.sparc import SparcLearner
from app.sim import ChildEnv
from app.supervisor import ScriptedSupervisor


class InsideDecision(SparcLearner):
    """The deferred schedule as it was before issue 15's sixth step (its code): the surprise updates
    and the linear path's refit run inside the decision, before the next proposal, which then takes
    the networks' guess at its input. ``tests/test_deferred_rounds.py`` checks that the learner as
    it is makes the same records and weights, bit for bit."""

    def learn_urgent(self, obs: np.ndarray, executed_action: int) -> int:
        extra, regular = self._keep(obs, executed_action)
        refit(self)
        if extra:
            with torch.no_grad():
                self._only_new = self._prior > 0
                for _ in range(extra):
                    self._update()
            self._only_new = False
        return regular


def cost(config: dict[str, Any], steps: int, seeds: int) -> float:
    """CPU per decision (ms) of ``seeds`` fresh sessions of ``steps`` decisions each."""
    total = 0.0
    for seed in range(seeds):
        interaction = Interaction(ChildEnv("high"), make_learner("sparc", seed=seed, **config))
        interaction.reset(seed=seed)
        supervisor = ScriptedSupervisor()
        start = time.process_time()
        for _ in range(steps):
            interaction.step(supervisor)
        total += time.process_time() - start
    return total / (steps * seeds) * 1000


def critical(learner: type[SparcLearner], steps: int, seeds: int) -> dict[str, float]:
    """Thread CPU per decision (ms) of the live schedule: on the critical path (mean, p90, p99) and after."""
    on, after = [], []
    for seed in range(seeds):
        interaction = Interaction(ChildEnv("high"), learner(seed=seed), defer_rounds=True)
        interaction.reset(seed=seed)
        supervisor = ScriptedSupervisor()
        for _ in range(steps):
            proposal = interaction.propose()
            answer = supervisor(interaction.observation, int(proposal.action))
            t0 = time.thread_time()
            interaction.decide(answer)
            interaction.propose()
            t1 = time.thread_time()
            interaction.settle()
            on.append((t1 - t0) * 1000)
            after.append((time.thread_time() - t1) * 1000)
    q = statistics.quantiles(on, n=100) if len(on) > 1 else on * 99
    return {"mean": statistics.fmean(on), "p90": q[89], "p99": q[98], "after": statistics.fmean(after)}


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=75)
    parser.add_argument("--seeds", type=int, default=6)
    args = parser.parse_args(argv)
    if args.steps <= 0 or args.seeds <= 0:
        parser.error("--steps and --seeds must be positive")
    configure_torch()  # one thread, as the server and the CLI run torch
    variants: list[tuple[str, dict[str, Any]]] = [
        ("the default (the tree proposes)", {}),
        ("the linear path instead (tree_decisions=0)", {"tree_decisions": 0}),
        ("the networks alone (no tree, linear_decisions=0)", {"linear_decisions": 0, "tree_decisions": 0}),
    ]
    for label, config in variants:
        print(f"{label}: {cost(config, args.steps, args.seeds):.2f} ms per decision")
    print("\nThe live schedule, thread CPU per decision (the default learner):")
    print("| the learner | critical path: mean | p90 | p99 | after the response: mean |")
    print("|---|---:|---:|---:|---:|")
    for label, kind in (("as it was (all inside the decision)", InsideDecision), ("as it is", SparcLearner)):
        c = critical(kind, args.steps, args.seeds)
        cells = " | ".join(f"{c[k]:.3f} ms" for k in ("mean", "p90", "p99", "after"))
        print(f"| {label} | {cells} |")


if __name__ == "__main__":
    main()
