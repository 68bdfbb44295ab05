"""A sparc learner pretrained on earlier children, then supervised on a new one.

Each seed's learner is supervised (scripted, perfect supervisor) for ``--pretrain`` steps on each
earlier child, env seeds ``seed + 10000`` and ``seed + 20000``, then on the new child (env seed
``seed``, as the from-scratch run) for ``--steps`` steps. Three starts: from scratch; pretrained
as it is (weights, optimiser and replay carried on); pretrained and marked with
``SparcLearner.as_prior()`` (what ``sparc retrain`` saves). Both directions: high + asymmetric
then low, and low + asymmetric then high.

Run: ``.venv/bin/python -m bench.pretrained [--seeds 20] [--steps 1000] [--pretrain 1000]``
(``docs/learners.md``, "Starting from earlier children", has the figures).
"""

from __future__ import annotations

import argparse
from multiprocessing import Pool
from typing import Any

import numpy as np

CASES: tuple[tuple[tuple[str, ...], str], ...] = (
    (("high", "asymmetric"), "low"),
    (("low", "asymmetric"), "high"),
)
STARTS: tuple[str, ...] = ("scratch", "as-is", "prior")
SEED_OFFSETS: tuple[int, ...] = (10_000, 20_000)


def run(args: tuple[str, tuple[str, ...], str, int, int, int]) -> np.ndarray:
    """One seed: pretraining (unless from scratch), then the new child; interventions per step."""
    import torch

    from app.engine import Interaction
    from app.learner import make_learner
    from app.sim import ChildEnv, get_profile
    from app.supervisor import ScriptedSupervisor

    start, earlier, new, seed, pretrain, steps = args
    torch.set_num_threads(1)
    learner: Any = make_learner("sparc", seed=seed)
    if start != "scratch":
        for name, offset in zip(earlier, SEED_OFFSETS, strict=True):
            p = get_profile(name)
            interaction = Interaction(ChildEnv(p), learner)
            interaction.reset(seed=seed + offset)
            teacher = ScriptedSupervisor(p.motivation_threshold, p.engagement_threshold)
            for _ in range(pretrain):
                interaction.step(teacher)
        if start == "prior":
            learner.as_prior()
    p = get_profile(new)
    interaction = Interaction(ChildEnv(p), learner)
    interaction.reset(seed=seed)
    supervisor = ScriptedSupervisor(p.motivation_threshold, p.engagement_threshold)
    return np.array([interaction.step(supervisor).intervened for _ in range(steps)], dtype=bool)


def main(argv: list[str] | None = None) -> None:
    """Print a markdown table: interventions in the first 100 steps and in all, mean ± sd."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--pretrain", type=int, default=1000, help="supervised steps per earlier child")
    parser.add_argument("--workers", type=int, default=2)
    a = parser.parse_args(argv)
    print(f"| earlier children | new child | start | first 100 | all {a.steps} |")
    print("|---|---|---|---:|---:|")
    with Pool(a.workers) as pool:
        for earlier, new in CASES:
            for start in STARTS:
                tasks = [(start, earlier, new, s, a.pretrain, a.steps) for s in range(a.seeds)]
                res = np.array(pool.map(run, tasks))
                first, total = res[:, :100].sum(axis=1), res.sum(axis=1)
                print(
                    f"| {' + '.join(earlier)} | {new} | {start}"
                    f" | {first.mean():.1f} ± {first.std(ddof=1):.1f}"
                    f" | {total.mean():.1f} ± {total.std(ddof=1):.1f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
