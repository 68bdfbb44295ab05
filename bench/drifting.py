"""Children who are hard to follow: thresholds that drift slowly, and a noisy view of the child.

    .venv/bin/python -m bench.drifting [--seeds 20] [--learners sparc,logreg,rule] [--parts drift,noise]
    .venv/bin/python -m bench.drifting --config '{"replay_half_life": 100}'   # sparc's knobs

- ``drift``: each of the paper's three children with thresholds drifting by ``--by`` (0.2; to
  0.95 where that leaves [0, 1]) over the run; the supervisor follows them (``FollowingSupervisor``).
- ``noise``: each child seen through Gaussian noise of ``--noise`` (0.05) per value; the
  supervisor judges the true state. ``rule`` is the supervisor's exact rule applied to the noisy
  view (the floor a learner that sees only that view can reach, on average).
- ``fixed``: each child at its drifted end (0.8/0.8 for ``high``...), the reference for ``drift``.
- ``own``: each child as it is (no drift, no noise): the no-regression check.

Per learner and part: interventions in the first 100, in all, the last-200 rate (mean over
seeds and children), and CPU ms per decision (``process_time`` of the whole run over its steps).
Runs are spread over ``--jobs`` worker processes (1: in this process).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench.common import pool_map

CHILDREN: tuple[str, ...] = ("high", "asymmetric", "low")
PARTS: tuple[str, ...] = ("drift", "noise", "fixed", "own")


@dataclass(frozen=True, slots=True)
class Task:
    """One run."""

    part: str
    learner: str
    child: str
    seed: int
    steps: int
    by: float
    noise: float
    config: dict[str, Any] = field(default_factory=dict, compare=False)


class RuleOnView:
    """The supervisor's rule, at the child's current thresholds, applied to what the learner sees."""

    name = "rule"

    def __init__(self, env: Any) -> None:
        self.env = env

    def propose(self, obs: np.ndarray) -> Any:
        from app.domain import N_ACTIONS, Proposal
        from app.supervisor import paper_rule

        p = self.env.profile
        action = int(paper_rule(obs, p.motivation_threshold, p.engagement_threshold))
        return Proposal(action, tuple(1.0 if a == action else -1.0 for a in range(N_ACTIONS)), 1.0)

    def learn(self, obs: np.ndarray, executed_action: int) -> None:
        pass

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass


def run_task(task: Task) -> tuple[Task, np.ndarray, float]:
    """One run: its interventions per step and its CPU seconds per decision."""
    import torch

    from app.engine import run
    from app.learner import make_learner
    from app.sim import ChildEnv, ChildProfile, ThresholdDrift, get_profile
    from app.supervisor import FollowingSupervisor

    torch.set_num_threads(1)
    drift = ThresholdDrift(task.by, task.steps) if task.part == "drift" else None
    profile = get_profile(task.child)
    if task.part == "fixed":
        end = ThresholdDrift(task.by, 1).at(profile, 1)
        profile = ChildProfile(end.motivation_threshold, end.engagement_threshold, task.child)
    noise = task.noise if task.part == "noise" else 0.0
    env = ChildEnv(profile, drift=drift, observation_noise=noise)
    learner: Any
    if task.learner == "rule":
        learner = RuleOnView(env)
    else:
        config = task.config if task.learner == "sparc" else {}
        learner = make_learner(task.learner, seed=task.seed, **config)
    started = time.process_time()
    records = run(env, learner, FollowingSupervisor(env), task.steps, seed=task.seed)
    cpu = (time.process_time() - started) / task.steps
    return task, np.array([r.intervened for r in records], dtype=bool), cpu


def summary(results: list[tuple[Task, np.ndarray, float]]) -> str:
    """A markdown table: per part and learner, means over children and seeds (and per child)."""
    groups: dict[tuple[str, str], list[tuple[Task, np.ndarray, float]]] = {}
    for r in results:
        groups.setdefault((r[0].part, r[0].learner), []).append(r)
    lines = [
        "| part | learner | first 100 | total | last 200, % | per child last 200, % | ms/decision |",
        "|---|---|---:|---:|---:|---|---:|",
    ]
    for (part, learner), rows in groups.items():
        first = np.mean([x[:100].sum() for _, x, _ in rows])
        total = np.mean([x.sum() for _, x, _ in rows])
        last = 100 * np.mean([x[-200:].mean() for _, x, _ in rows])
        per = " / ".join(
            f"{100 * np.mean([x[-200:].mean() for t, x, _ in rows if t.child == c]):.1f}"
            for c in CHILDREN
            if any(t.child == c for t, _, _ in rows)
        )
        cpu = 1000 * np.mean([c for _, _, c in rows])
        lines.append(f"| {part} | {learner} | {first:.1f} | {total:.1f} | {last:.2f} | {per} | {cpu:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--learners", default="sparc")
    parser.add_argument("--parts", default="drift,noise")
    parser.add_argument("--children", default=",".join(CHILDREN))
    parser.add_argument("--by", type=float, default=0.2)
    parser.add_argument("--noise", type=float, default=0.05)
    parser.add_argument("--config", default="{}", help="sparc's config overrides, as JSON")
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args(argv)
    config = json.loads(args.config)
    parts = [p for p in args.parts.split(",") if p]
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        parser.error(f"unknown parts {unknown}: expected some of {', '.join(PARTS)}")
    all_tasks = [
        Task(part, learner, child, seed, args.steps, args.by, args.noise, config)
        for part in parts
        for learner in args.learners.split(",")
        for child in args.children.split(",")
        for seed in range(args.seeds)
    ]
    results = list(pool_map(run_task, all_tasks, jobs=args.jobs))
    print(summary(results))


if __name__ == "__main__":
    main()
