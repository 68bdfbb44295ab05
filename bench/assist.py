"""Supervision that protects the supervisor's attention: windows, warnings, exclusions, the guard.

Every run here is headless (``app.engine.Interaction``) with the person-like supervisor
(``app.supervisor.PersonSupervisor``): the driver computes each proposal's window with the live
layer's own policy function (``app.sessions.countdown``) and tells the supervisor, as the page
would show it. The warnings and the attention guard are the live layer's own classes
(``app.sessions.warnings.WarningIndex``, ``app.live.attention.AttentionGuard``), fed the same
records. ``docs/supervision.md`` explains the designs; ``bench/assist_report.py`` writes the part.

Run: ``.venv/bin/python -m bench.assist [--quick] [--seeds 20] [--steps 1000] [--jobs 2]``
(``python -m bench`` runs it as the ``assist`` part of ``docs/benchmarks.md``).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np

from app.domain import (
    SCALED_MAX_S,
    SCALED_MIN_S,
    CountdownPolicy,
    Decision,
    DecisionKind,
    GuardSettings,
    SessionSpec,
)
from bench.common import Context, pool_map

PROFILES: tuple[str, ...] = ("high", "asymmetric", "low")
FIXED_S = 3.0
"""The method's human study: 3 s per proposal."""
SHAPES: dict[str, float] = {"linear": 1.0, "square root": 0.5, "square": 2.0}
"""Mappings of ``1 - confidence`` to the window measured against each other (linear is the policy's)."""
CONFIRM_BELOW = 0.2
"""The ``confirm_below`` of the row with explicit confirmation."""
WARNING_VARIANTS: tuple[tuple[str, float, tuple[int, ...], bool], ...] = (
    ("standardised", 0.1, (0, 1, 2), True),
    ("standardised", 0.25, (0, 1, 2), True),
    ("standardised", 0.5, (0, 1, 2), True),
    ("standardised", 1.0, (0, 1, 2), True),
    ("standardised, no performance", 0.25, (1, 2), True),
    ("standardised, no performance", 0.5, (1, 2), True),
    ("raw state / 0.29", 0.25, (0, 1, 2), False),
)
"""(space, radius, inputs used, the learner's standardisation) of each warning index measured."""
ASK_ABOVE = 0.5
"""The ``ask_above_refusal`` of the row where the guard asks for a choice."""
WALK_AWAY_AT = 300
RUBBER_STAMP_MS = 100.0
EXCLUSION_MODES: tuple[tuple[str, str, int | None], ...] = (
    ("perfect", "perfect supervision", None),
    ("imperfect", "imperfect, nothing excluded", None),
    ("excluded", "imperfect, every wrong step excluded (32 relearning updates, the default)", None),
    ("slips", "imperfect, only its wrong choices excluded", None),
    ("excluded", "imperfect, every wrong step excluded, no relearning", 0),
    ("excluded", "imperfect, every wrong step excluded, 8 relearning updates", 8),
    ("excluded", "imperfect, every wrong step excluded, 64 relearning updates", 64),
)
"""(mode, label, relearning updates: None = the learner's default) of the exclusion runs."""


# -- the windows -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Windows:
    """A countdown policy as the bench runs it: fixed, or scaled with a mapping's shape."""

    policy: CountdownPolicy
    low_s: float = SCALED_MIN_S
    high_s: float = SCALED_MAX_S
    shape: float = 1.0
    confirm_below: float = 0.0

    def window(self, confidence: float) -> float | None:
        """The live layer's window for this confidence (for ``shape`` 1 exactly its function)."""
        from app.sessions.countdown import scaled_window, window_for

        if self.policy is CountdownPolicy.SCALED and self.shape != 1.0:
            if confidence < self.confirm_below:
                return None
            return scaled_window(confidence, self.low_s, self.high_s, self.shape)
        spec = SessionSpec(
            name="bench",
            countdown_s=FIXED_S,
            countdown_policy=self.policy,
            countdown_min_s=self.low_s,
            countdown_max_s=self.high_s,
            confirm_below=self.confirm_below,
        )
        return window_for(spec, confidence)


FIXED = Windows(CountdownPolicy.FIXED)


@dataclass(frozen=True, slots=True)
class Task:
    """One seeded session with the person-like supervisor."""

    profile: str
    seed: int
    steps: int
    windows: Windows = FIXED
    warnings: bool = False
    """Also keep every warning index of :data:`WARNING_VARIANTS`."""
    walk_away_at: int | None = None
    """The supervisor stops answering from this step on (the guard's test)."""
    rubber_stamp: bool = False
    """The supervisor accepts everything at :data:`RUBBER_STAMP_MS` (the guard's test)."""
    pretrain: bool = False
    """First supervise the same learner on a high and an asymmetric child (prior sessions)."""
    ask_above: float | None = None
    """The guard's ``ask_above_refusal`` (``None``: off, the default)."""


@dataclass(slots=True)
class Outcome:
    """Per step of one run."""

    task: Task
    window: np.ndarray
    """The window given (s); NaN: it waited for an explicit decision."""
    wrong: np.ndarray
    """The proposal is not what the child's rule wants."""
    slow_wrong: np.ndarray
    """A wrong proposal ran because the supervisor, who would have overridden it, was too slow."""
    busy_s: np.ndarray
    """The supervisor's time on the proposal: its response time, or the window if that ran out."""
    warned: dict[str, np.ndarray] = field(default_factory=dict)
    """Per warning variant: the proposal carried a warning."""
    guard: dict[str, float] = field(default_factory=dict)
    """``paused_at`` and ``notice_at``: the first step (NaN: never); ``pauses`` and ``notices``:
    how many times (a pause is resumed at once); ``asked``: share of proposals that waited."""


def _pretrain(learner: Any, task: Task, index: dict[str, Any]) -> None:
    """Supervise ``learner`` on a high then an asymmetric child; their setbacks go to ``index``."""
    from app.engine import Interaction
    from app.sim import ChildEnv, get_profile
    from app.supervisor import PersonSupervisor, ScriptedSupervisor

    for n, name in enumerate(("high", "asymmetric")):
        p = get_profile(name)
        rule = ScriptedSupervisor(p.motivation_threshold, p.engagement_threshold)
        person = PersonSupervisor(rule, seed=task.seed + 10_000 * (n + 1))
        earlier = Interaction(ChildEnv(p), learner)
        earlier.reset(seed=task.seed + 10_000 * (n + 1))
        for _ in range(task.steps):
            record = earlier.step(person)
            for idx in index.values():
                idx.observe(f"prior-{name}", record)
    learner.as_prior()


def run_task(task: Task) -> Outcome:
    """One session: each proposal gets its window, the person answers in time or not."""
    import torch

    from app.engine import Interaction
    from app.experiment import PERSON_SEED_OFFSET
    from app.learner import make_learner
    from app.live.attention import AttentionGuard
    from app.sessions.warnings import WarningIndex
    from app.sim import ChildEnv, get_profile
    from app.supervisor import PersonSupervisor, ScriptedSupervisor

    torch.set_num_threads(1)
    p = get_profile(task.profile)
    rule = ScriptedSupervisor(p.motivation_threshold, p.engagement_threshold)
    person = PersonSupervisor(rule, seed=task.seed + PERSON_SEED_OFFSET)
    learner = make_learner("sparc", seed=task.seed)
    index = (
        {variant_name(v): WarningIndex(radius=v[1], use=v[2]) for v in WARNING_VARIANTS}
        if task.warnings
        else {}
    )
    if task.pretrain:
        _pretrain(learner, task, index)
    interaction = Interaction(ChildEnv(p), learner)
    interaction.reset(seed=task.seed)
    thresholds = (p.motivation_threshold, p.engagement_threshold)
    guard = AttentionGuard(GuardSettings(ask_above_refusal=task.ask_above), thresholds)
    out = Outcome(task, *(np.zeros(task.steps) for _ in range(4)))
    out.warned = {name: np.zeros(task.steps, dtype=bool) for name in index}
    first = {"paused_at": float("nan"), "notice_at": float("nan")}
    counts = {"pauses": 0, "notices": 0, "asked": 0}
    for i in range(task.steps):
        obs = interaction.observation
        proposal = interaction.propose()
        window = None if guard.asking else task.windows.window(proposal.confidence)
        counts["asked"] += guard.asking
        state = tuple(float(v) for v in obs)
        for v in WARNING_VARIANTS if task.warnings else ():
            warned = index[variant_name(v)].warnings(state, proposal.action, learner if v[3] else None)
            out.warned[variant_name(v)][i] = bool(warned)
        person.window_s = window
        response = person.respond(obs)
        answer: Decision | None = (
            None if response.missed else Decision(response.wanted, response.response_time_ms)
        )
        if task.rubber_stamp:
            answer = Decision(int(proposal.action), RUBBER_STAMP_MS)
        elif task.walk_away_at is not None and i >= task.walk_away_at:
            answer = None
        record = interaction.decide(answer)
        wrong = proposal.action != rule.policy(obs)
        out.window[i] = np.nan if window is None else window
        out.wrong[i] = wrong
        out.slow_wrong[i] = (
            wrong and record.decision is DecisionKind.TIMED_OUT and response.wanted != proposal.action
        )
        out.busy_s[i] = response.response_time_ms / 1000 if not response.missed else float(window or 0)
        for idx in index.values():
            idx.observe("session", record)
        stamped = guard.figures().rubber_stamp_streak
        guard.observe(record)
        if guard.figures().rubber_stamp_streak >= guard.settings.rubber_stamp_streak > stamped:
            counts["notices"] += 1
            first["notice_at"] = i if np.isnan(first["notice_at"]) else first["notice_at"]
        if guard.should_pause():
            counts["pauses"] += 1
            first["paused_at"] = i if np.isnan(first["paused_at"]) else first["paused_at"]
            if task.walk_away_at is not None:
                break
            guard.resumed()  # the supervisor comes back and resumes at once
    out.guard = {**first, **{k: float(v) for k, v in counts.items()}}
    out.guard["asked"] /= task.steps
    return out


def variant_name(v: tuple[str, float, tuple[int, ...], bool]) -> str:
    return f"{v[0]}, radius {v[1]:g}"


# -- the exclusions ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ExclusionTask:
    """One seeded session with the imperfect supervisor, whose slips are (or are not) taken back."""

    profile: str
    seed: int
    steps: int
    mode: str
    relearn: int | None = None


def run_exclusion(task: ExclusionTask) -> np.ndarray:
    """Per step: the proposal is not what the child's rule wants."""
    import torch

    from app.engine import Interaction
    from app.learner import make_learner
    from app.sim import ChildEnv, get_profile
    from app.supervisor import ImperfectSupervisor, ScriptedSupervisor

    torch.set_num_threads(1)
    p = get_profile(task.profile)
    rule = ScriptedSupervisor(p.motivation_threshold, p.engagement_threshold)
    supervisor: Any = rule
    if task.mode != "perfect":
        supervisor = ImperfectSupervisor(rule, wrong_p=0.1, miss_p=0.1, seed=task.seed)
    learner = make_learner("sparc", seed=task.seed)
    if task.relearn is not None:
        learner.forget = partial(learner.forget, relearn=task.relearn)  # type: ignore[attr-defined]
    interaction = Interaction(ChildEnv(p), learner)
    interaction.reset(seed=task.seed)
    wrong = np.zeros(task.steps, dtype=bool)
    for i in range(task.steps):
        obs = interaction.observation
        right = rule.policy(obs)
        record = interaction.step(supervisor)
        wrong[i] = record.proposed_action != right
        slipped = record.supervisor_action is not None and record.supervisor_action != right
        if (task.mode == "excluded" and record.executed_action != right) or (
            task.mode == "slips" and slipped
        ):
            interaction.exclude(record)
    return wrong


# -- the person-like supervisor on its own ---------------------------------------------------------

MARGINS: tuple[float, ...] = (0.0, 0.01, 0.03, 0.1, 0.3)
"""Distances of the motivation to its threshold at which the person's answers are sampled."""


def person_figures(draws: int = 4000) -> list[tuple[float, float, float, float, float]]:
    """Per margin: (margin, median and 90th percentile response time in ms, error rate, misses at 3 s)."""
    from app.supervisor import PersonSupervisor, ScriptedSupervisor

    rows = []
    for margin in MARGINS:
        person = PersonSupervisor(ScriptedSupervisor(0.6, 0.6), window_s=None, seed=1)
        obs = np.array([0.5, 0.95, 0.6 + margin], dtype=np.float32)
        answers = [person.respond(obs) for _ in range(draws)]
        rt = np.array([a.response_time_ms for a in answers])
        p50, p90 = np.percentile(rt, [50, 90])
        erred = float(np.mean([a.erred for a in answers]))
        rows.append((margin, float(p50), float(p90), erred, float(np.mean(rt > FIXED_S * 1000))))
    return rows


# -- measuring --------------------------------------------------------------------------------


@dataclass(slots=True)
class Results:
    """Everything the part measured, with its sizes."""

    seeds: int
    steps: int
    windows: dict[str, Windows]
    """The policies measured, by label, each scaled one tuned to the fixed mean window."""
    tuning: dict[str, list[tuple[float, float]]]
    """Per scaled label: (high_s tried, mean window it gave) in order."""
    outcomes: dict[str, list[Outcome]]
    exclusions: dict[str, dict[str, list[np.ndarray]]]
    """Per exclusion label, per profile: each seed's wrong-proposal flags."""
    pretrained: list[Outcome]
    walk_away: list[Outcome]
    rubber_stamp: list[Outcome]
    person: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    """:func:`person_figures`."""


def _tasks(seeds: int, steps: int, windows: Windows, **kw: Any) -> list[Task]:
    return [Task(p, s, steps, windows, **kw) for p in PROFILES for s in range(seeds)]


def mean_window(outcomes: Sequence[Outcome]) -> float:
    """The mean window over every proposal that had one."""
    return float(np.nanmean(np.concatenate([o.window for o in outcomes])))


def tune(seeds: int, steps: int, shape: float, jobs: int, *, rounds: int = 4) -> tuple[Windows, list, list]:
    """A scaled policy whose mean window is the fixed one's (within 2 %), ``high_s`` solved for.

    ``low_s`` stays at the default; the mean is linear in ``high_s`` for a given run, so each
    round moves ``high_s`` by the secant of the last one (the runs themselves move a little).
    """
    windows = Windows(CountdownPolicy.SCALED, shape=shape)
    tried: list[tuple[float, float]] = []
    outcomes: list[Outcome] = []
    for _ in range(rounds):
        outcomes = list(pool_map(run_task, _tasks(seeds, steps, windows), jobs=jobs))
        mean = mean_window(outcomes)
        tried.append((windows.high_s, mean))
        if abs(mean - FIXED_S) / FIXED_S <= 0.02:
            break
        low = windows.low_s
        high = min(60.0, max(low, low + (windows.high_s - low) * (FIXED_S - low) / max(mean - low, 1e-6)))
        windows = replace(windows, high_s=round(high, 2))
    return windows, tried, outcomes


def measure(*, seeds: int = 20, steps: int = 1000, jobs: int = 1) -> Results:
    """Every run of the part."""
    windows: dict[str, Windows] = {"fixed 3 s": FIXED}
    outcomes = {"fixed 3 s": list(pool_map(run_task, _tasks(seeds, steps, FIXED, warnings=True), jobs=jobs))}
    tuning: dict[str, list[tuple[float, float]]] = {}
    for name, shape in SHAPES.items():
        label = f"scaled, {name}"
        windows[label], tuning[label], outcomes[label] = tune(seeds, steps, shape, jobs)
    confirm = replace(windows["scaled, linear"], confirm_below=CONFIRM_BELOW)
    label = f"scaled, linear, confirm below {CONFIRM_BELOW:g}"
    windows[label] = confirm
    outcomes[label] = list(pool_map(run_task, _tasks(seeds, steps, confirm), jobs=jobs))
    label = f"fixed 3 s, guard asks at {ASK_ABOVE:.0%} refusals"
    windows[label] = FIXED
    outcomes[label] = list(pool_map(run_task, _tasks(seeds, steps, FIXED, ask_above=ASK_ABOVE), jobs=jobs))
    low = [Task("low", s, steps, FIXED, warnings=True, pretrain=True) for s in range(seeds)]
    pretrained = list(pool_map(run_task, low, jobs=jobs))
    walk = list(pool_map(run_task, _tasks(seeds, steps, FIXED, walk_away_at=WALK_AWAY_AT), jobs=jobs))
    stamp = list(pool_map(run_task, _tasks(seeds, min(steps, 200), FIXED, rubber_stamp=True), jobs=jobs))
    exclusions: dict[str, dict[str, list[np.ndarray]]] = {}
    for mode, label, relearn in EXCLUSION_MODES:
        tasks = [ExclusionTask(p, s, steps, mode, relearn) for p in PROFILES for s in range(seeds)]
        flags = list(pool_map(run_exclusion, tasks, jobs=jobs))
        exclusions[label] = {
            p: [f for t, f in zip(tasks, flags, strict=True) if t.profile == p] for p in PROFILES
        }
    person = person_figures(4000 if seeds > 2 else 200)
    return Results(seeds, steps, windows, tuning, outcomes, exclusions, pretrained, walk, stamp, person)


# -- entry point -----------------------------------------------------------------------------


def run(ctx: Context, *, seeds: int | None = None, steps: int | None = None) -> str:
    """Measure at the run's sizes and return the part (Markdown)."""
    from bench.assist_report import report

    seeds, steps = (seeds or 2, steps or 350) if ctx.quick else (seeds or 20, steps or 1000)
    return report(measure(seeds=seeds, steps=steps, jobs=min(ctx.n_jobs, 2)), ctx)


def main(argv: Sequence[str] | None = None) -> None:
    """Print the part."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke run)")
    parser.add_argument("--seeds", type=int)
    parser.add_argument("--steps", type=int)
    parser.add_argument("--jobs", type=int, help="worker processes (at most 2 are used)")
    args = parser.parse_args(argv)
    print(run(Context(quick=args.quick, jobs=args.jobs), seeds=args.seeds, steps=args.steps))


if __name__ == "__main__":
    main()
