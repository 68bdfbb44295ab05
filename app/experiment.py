"""The paper's experiment: many seeded runs of the supervised loop, and their summary.

Used by ``sparc simulate`` and by the benchmarks. Each run is one :func:`app.engine.run` of a
fresh child, learner and scripted supervisor; runs are independent, so they are spread over
worker processes.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.domain import Condition, LearnerName
from app.engine import StepRecord, run
from app.learner import configure_torch, make_learner
from app.sim import ChildEnv, ChildProfile, ProfileChange, ThresholdDrift, get_dynamics, get_profile
from app.supervisor import FollowingSupervisor, PersonSupervisor, ScriptedSupervisor


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One run: which child, which learner, which condition, which seed, how long."""

    profile: ChildProfile
    learner: str
    seed: int
    steps: int
    condition: Condition = Condition.SUPERVISED
    learner_state: dict[str, Any] | None = field(default=None, compare=False, repr=False)
    """A pretrained learner's state, loaded before the run starts."""
    person: dict[str, float] | None = None
    """Supervise with :class:`~app.supervisor.PersonSupervisor` (these are its settings, e.g.
    ``window_s``, ``error_p``) instead of the scripted rule; ``None``: the scripted rule."""
    change: ProfileChange | None = None
    """The child's thresholds change during the run; the supervisor follows them."""
    dynamics: str = "default"
    """The child model's dynamics, by name (``app.sim.DYNAMICS``)."""
    drift: float | None = None
    """The child's thresholds drift by this over the run (``app.sim.ThresholdDrift``); the
    supervisor follows them. ``None``: they do not drift."""
    noise: float = 0.0
    """The learner sees the state plus N(0, this) per value; the supervisor judges the true state."""

    @property
    def label(self) -> str:
        """``condition/profile/learner``: the group the run belongs to (``a→b`` for a change)."""
        child = self.profile.name if self.change is None else f"{self.profile.name}→{self.change.to.name}"
        extras = [self.dynamics] if self.dynamics != "default" else []
        extras += [f"drift {self.drift:+g}"] if self.drift is not None else []
        extras += [f"noise {self.noise:g}"] if self.noise else []
        if extras:
            child += f" ({', '.join(extras)})"
        return f"{self.condition}/{child}/{self.learner}"

    def env(self) -> ChildEnv:
        """The run's child, fresh."""
        drift = None if self.drift is None else ThresholdDrift(self.drift, self.steps)
        return ChildEnv(
            self.profile,
            dynamics=get_dynamics(self.dynamics),
            change=self.change,
            drift=drift,
            observation_noise=self.noise,
        )


@dataclass(slots=True)
class RunResult:
    """The records of one run, with its spec."""

    spec: RunSpec
    records: list[StepRecord]

    def column(self, name: str) -> np.ndarray:
        """One field of every record as an array."""
        return np.array([getattr(r, name) for r in self.records])


def parse_profile(text: str) -> ChildProfile:
    """``high``, ``asymmetric``, ``low`` or a custom ``MOTIVATION,ENGAGEMENT`` pair of thresholds."""
    text = text.strip()
    if "," in text:
        parts = text.split(",")
        try:
            m, e = (float(p) for p in parts)
        except ValueError:
            raise ValueError(
                f"custom profile {text!r} must be two numbers MOTIVATION,ENGAGEMENT, e.g. 0.7,0.5"
            ) from None
        profile = ChildProfile(m, e, f"custom-{m:g}-{e:g}")
        return profile
    return get_profile(text)


def run_one(spec: RunSpec) -> RunResult:
    """One seeded run of the loop with the scripted, omniscient supervisor (or the person-like one)."""
    env = spec.env()
    learner = make_learner(spec.learner, seed=spec.seed)
    if spec.learner_state is not None:
        learner.load_state_dict(spec.learner_state)
    supervisor: Any = (
        ScriptedSupervisor(spec.profile.motivation_threshold, spec.profile.engagement_threshold)
        if spec.change is None and spec.drift is None and not spec.noise
        else FollowingSupervisor(env)
    )
    if spec.person is not None:
        supervisor = PersonSupervisor(supervisor, seed=spec.seed + PERSON_SEED_OFFSET, **spec.person)
    records = run(env, learner, supervisor, spec.steps, seed=spec.seed, condition=spec.condition)
    return RunResult(spec, records)


#: A person-like supervisor's seed is the run's plus this (its stream is not the learner's).
PERSON_SEED_OFFSET = 7919


def default_jobs() -> int:
    """Worker processes: one per core, at most the runs there are."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def run_many(
    specs: Sequence[RunSpec],
    *,
    jobs: int | None = None,
    on_result: Callable[[RunResult], None] | None = None,
) -> list[RunResult]:
    """Run every spec (in worker processes when ``jobs > 1``); results in the order of ``specs``."""
    jobs = default_jobs() if jobs is None else jobs
    results: list[RunResult] = []
    for result in _iter_results(specs, jobs):
        if on_result is not None:
            on_result(result)
        results.append(result)
    return results


def _iter_results(specs: Sequence[RunSpec], jobs: int) -> Iterator[RunResult]:
    if jobs <= 1 or len(specs) <= 1:
        yield from map(run_one, specs)
        return
    import multiprocessing as mp

    # forkserver/spawn keep torch's threads out of the children; chunks amortise the start-up.
    ctx: Any
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        # Import torch and the learners once in the fork server; workers fork with them loaded.
        ctx.set_forkserver_preload(["app.experiment", "app.learner.paper", "app.learner.sparc"])
    else:  # pragma: no cover - not on Linux
        ctx = mp.get_context("spawn")
    workers = min(jobs, len(specs))
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=configure_torch) as pool:
        yield from pool.map(run_one, specs, chunksize=max(1, len(specs) // (jobs * 4)))


def build_specs(
    profiles: Iterable[ChildProfile],
    learner: str,
    seeds: int,
    steps: int,
    condition: Condition | str = Condition.SUPERVISED,
    *,
    baseline: bool = True,
    learner_state: dict[str, Any] | None = None,
    person: dict[str, float] | None = None,
    change: ProfileChange | None = None,
    dynamics: str = "default",
    drift: float | None = None,
    noise: float = 0.0,
) -> list[RunSpec]:
    """The experiment's runs: each profile with ``learner``, plus the random baseline on ``high``.

    ``change`` changes every child's thresholds during the run, ``drift`` makes them drift over
    it, ``noise`` blurs what the learner sees (the baseline's too)."""
    LearnerName.parse(learner)
    get_dynamics(dynamics)
    if drift is not None:
        ThresholdDrift(drift, max(1, steps))  # checks the value
    ChildEnv(observation_noise=noise)  # checks the value
    if change is not None and change.at >= steps:
        raise ValueError(
            f"the change of profile at step {change.at} must come before the end ({steps} steps)"
        )
    kind: Condition = Condition.parse(condition)
    if seeds <= 0:
        raise ValueError(f"seeds must be positive, got {seeds}")
    if steps <= 0:
        raise ValueError(f"steps must be positive, got {steps}")
    specs = [
        RunSpec(profile, learner, seed, steps, kind, learner_state, person, change, dynamics, drift, noise)
        for profile in profiles
        for seed in range(seeds)
    ]
    if baseline:
        specs += [
            RunSpec(
                get_profile("high"),
                "random",
                seed,
                steps,
                Condition.UNSUPERVISED,
                None,
                None,
                change,
                dynamics,
                drift,
                noise,
            )
            for seed in range(seeds)
        ]
    return specs


# -- summaries -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class GroupSummary:
    """Per condition/profile/learner: the figures the paper and our issues ask for."""

    label: str
    runs: int
    steps: int
    interventions_mean: float
    interventions_std: float
    rate_first_100: float
    rate_last_200: float
    performance_start: float
    performance_end: float


def group_results(results: Iterable[RunResult]) -> dict[str, list[RunResult]]:
    """Results by ``condition/profile/learner``, in first-seen order."""
    groups: dict[str, list[RunResult]] = {}
    for r in results:
        groups.setdefault(r.spec.label, []).append(r)
    return groups


def summarise(results: Iterable[RunResult]) -> list[GroupSummary]:
    """One summary row per group of runs."""
    rows = []
    for label, runs in group_results(results).items():
        inter = np.stack([r.column("intervened").astype(float) for r in runs])
        steps = inter.shape[1]
        totals = inter.sum(axis=1)
        first = inter[:, : min(100, steps)].mean()
        last = inter[:, -min(200, steps) :].mean()
        p_start = np.mean([r.records[0].state[0] for r in runs])
        p_end = np.mean([r.records[-1].state_after[0] for r in runs])
        rows.append(
            GroupSummary(
                label=label,
                runs=len(runs),
                steps=steps,
                interventions_mean=float(totals.mean()),
                interventions_std=float(totals.std()),
                rate_first_100=float(first),
                rate_last_200=float(last),
                performance_start=float(p_start),
                performance_end=float(p_end),
            )
        )
    return rows


TIDY_COLUMNS: tuple[str, ...] = (
    "condition",
    "profile",
    "learner",
    "seed",
    "step",
    "performance",
    "engagement",
    "motivation",
    "proposed_action",
    "executed_action",
    "intervened",
    "confidence",
)


def tidy_rows(results: Iterable[RunResult]) -> dict[str, list[Any]]:
    """The experiment as tidy columns, one row per step (the state is the state before the step)."""
    from app.domain import Action

    cols: dict[str, list[Any]] = {c: [] for c in TIDY_COLUMNS}
    for r in results:
        s = r.spec
        for rec in r.records:
            cols["condition"].append(s.condition)
            cols["profile"].append(s.profile.name)
            cols["learner"].append(s.learner)
            cols["seed"].append(s.seed)
            cols["step"].append(rec.step)
            cols["performance"].append(rec.state[0])
            cols["engagement"].append(rec.state[1])
            cols["motivation"].append(rec.state[2])
            cols["proposed_action"].append(Action(rec.proposed_action).label)
            cols["executed_action"].append(Action(rec.executed_action).label)
            cols["intervened"].append(rec.intervened)
            cols["confidence"].append(rec.confidence)
    return cols


def write_csv(results: Iterable[RunResult], path: Path) -> Path:
    """The tidy rows as CSV (booleans as ``true``/``false``, floats at full precision)."""
    cols = tidy_rows(results)
    cols["intervened"] = ["true" if v else "false" for v in cols["intervened"]]
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(cols)
        writer.writerows(zip(*cols.values(), strict=True))
    return path
