"""The young tree against a rule that is not thresholds on the inputs (``docs/learners.md``).

    .venv/bin/python -m bench.oblique [--seeds 20] [--mix 0.35] [--steps 1000]

The scripted supervisor's rule on mixed inputs: ``paper_rule`` on ``(1 - k) e + k m`` and
``(1 - k) m + k e`` (thresholds 0.6; ``k = 0`` is the scripted supervisor), the ``high`` child,
``sparc`` as it is (the tree beside the rest), with the tree alone, and without the tree.
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Sequence
from typing import Any

import numpy as np

from app.engine import Interaction
from app.learner import make_learner
from app.learner.base import configure_torch
from app.sim import ChildEnv
from app.supervisor import paper_rule


class Oblique:
    """The paper's rule on inputs mixed by ``mix`` (0: the scripted supervisor's own)."""

    def __init__(self, mix: float) -> None:
        self.mix = mix

    def __call__(self, obs: np.ndarray, proposed_action: int) -> int:
        p, e, m = (float(v) for v in np.asarray(obs).reshape(-1)[:3])
        k = self.mix
        return int(paper_rule((p, (1 - k) * e + k * m, (1 - k) * m + k * e), 0.6, 0.6))


def interventions(config: dict[str, Any], mix: float, steps: int, seed: int) -> list[bool]:
    """Whether the supervisor stepped in, step by step, in one session."""
    interaction = Interaction(ChildEnv("high"), make_learner("sparc", seed=seed, **config))
    interaction.reset(seed=seed)
    supervisor = Oblique(mix)
    return [bool(interaction.step(supervisor).intervened) for _ in range(steps)]


VARIANTS: list[tuple[str, dict[str, Any]]] = [
    ("`sparc` (the tree beside the rest)", {}),
    ("the tree alone", {"tree_slack": 10**9}),
    ("without the tree (`tree_decisions=0`)", {"tree_decisions": 0}),
]


def _spread(values: list[int]) -> float:
    return statistics.stdev(values) if len(values) > 1 else 0.0


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--mix", type=float, default=0.35)
    parser.add_argument("--steps", type=int, default=1000)
    args = parser.parse_args(argv)
    if args.seeds <= 0 or args.steps < 200:
        parser.error("--seeds must be positive and --steps at least 200")
    if not 0.0 <= args.mix <= 0.5:
        parser.error("--mix must be in [0, 0.5]")
    configure_torch()
    print("| k | learner | first 100 | all | last 200 |\n|---:|---|---:|---:|---:|")
    for label, config in VARIANTS:
        runs = [interventions(config, args.mix, args.steps, seed) for seed in range(args.seeds)]
        first = [sum(r[:100]) for r in runs]
        total = [sum(r) for r in runs]
        last = statistics.mean(sum(r[-200:]) / 2 for r in runs)
        print(
            f"| {args.mix:g} | {label} | {statistics.mean(first):.1f} ± {_spread(first):.1f} "
            f"| {statistics.mean(total):.1f} ± {_spread(total):.1f} | {last:.2f} % |",
            flush=True,
        )


if __name__ == "__main__":
    main()
