"""What a young ``sparc`` learner costs per decision, with and without its tree and linear path.

    .venv/bin/python -m bench.young [--steps 75] [--seeds 6]

The live load's sessions are young (60-75 decisions each): one headless session per seed through
``Interaction.step`` on the ``high`` child with the scripted supervisor, ``process_time`` per
decision over its first ``--steps`` decisions: the default learner (its tree proposes), the linear
path instead (``tree_decisions=0``), and the networks alone. A live decision waits for all of it
(the engine learns each decision whole).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from typing import Any

from app.engine import Interaction
from app.learner import make_learner
from app.learner.base import configure_torch
from app.sim import ChildEnv
from app.supervisor import ScriptedSupervisor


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


if __name__ == "__main__":
    main()
