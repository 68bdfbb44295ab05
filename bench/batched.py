"""Batched training across sessions (issue 15): S sessions' regular updates as S calls, or as one.

    .venv/bin/python -m bench.batched [--sessions 1 8 50] [--repeats 30]

Each of S ``sparc`` learners has 300 decisions of a supervised child. *Separate*: one regular
update per learner (a minibatch from its replay, backward, Adam: one of ``learn``'s updates) — what S
sessions' rounds cost one after the other today. *Batched*: the same arithmetic as one call over
all of them — the S minibatches drawn as before, concatenated, then one backward of an ensemble
with S × members networks (sessions as a batch dimension of ``baddbmm``) and one Adam step over
the S sessions' parameters. CPU time of this thread (``time.thread_time``), median of repeats,
per session; torch on one thread (``configure_torch``).
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import torch

from app.engine import run
from app.learner import configure_torch, make_learner
from app.learner.sparc import Ensemble
from app.sim import ChildEnv
from app.supervisor import ScriptedSupervisor


def learners(n: int) -> list[Any]:
    out = []
    for seed in range(n):
        learner = make_learner("sparc", seed=seed)
        run(ChildEnv("low"), learner, ScriptedSupervisor(0.9, 0.9), 300, seed=seed)
        out.append(learner)
    return out


def update(learner: Any, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """One learner's minibatch, standardised: inputs and one-hot actions (its parts' public API)."""
    rows = learner.inputs(learner.replay.minibatch(generator))
    return rows[..., :3], rows[..., 3:]


def separate(group: list[Any], generator: torch.Generator) -> float:
    t0 = time.thread_time()
    with torch.no_grad():
        for learner in group:
            x, onehot = update(learner, generator)
            learner.net.backward(x, onehot)
            learner.net.adam_step(0.01, 0.9, 0.999, 1e-8)
    return time.thread_time() - t0


def batched(group: list[Any], net: Ensemble, generator: torch.Generator) -> float:
    t0 = time.thread_time()
    with torch.no_grad():
        xs, ys = zip(*(update(learner, generator) for learner in group), strict=True)
        net.backward(torch.cat(xs), torch.cat(ys))
        net.adam_step(0.01, 0.9, 0.999, 1e-8)
    return time.thread_time() - t0


def measure(n: int, repeats: int) -> tuple[float, float]:
    """Per-session CPU ms of one regular update: separately, batched."""
    group = learners(n)
    c = group[0].config
    net = Ensemble(n * c.members, c.hidden, group[0].net.inputs)  # as wide as the learners' (an age too)
    for i, learner in enumerate(group):  # the sessions' weights, side by side
        k = c.members
        for name, view in net.params.items():
            view[i * k : (i + 1) * k].copy_(learner.net.params[name])
    generator = torch.Generator().manual_seed(0)
    sep = [separate(group, generator) for _ in range(repeats)]
    bat = [batched(group, net, generator) for _ in range(repeats)]
    return 1000 * statistics.median(sep) / n, 1000 * statistics.median(bat) / n


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, nargs="+", default=[1, 8, 50])
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args(argv)
    if min(args.sessions) < 1 or args.repeats < 1:
        parser.error("--sessions and --repeats must be positive")
    configure_torch()
    print("| sessions | separate, ms per session | batched, ms per session |")
    print("|---:|---:|---:|")
    for n in args.sessions:
        sep, bat = measure(n, args.repeats)
        print(f"| {n} | {sep:.3f} | {bat:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
