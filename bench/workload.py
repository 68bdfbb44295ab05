"""The supervisor's workload: how many interventions each learner needs, and what it learns.

For each profile and learner, seeded runs supervised by the paper's scripted, omniscient
supervisor; then the same learners after pretraining on other children, under an imperfect
supervisor, and acting alone after their supervised session.

Run: ``.venv/bin/python -m bench.workload [--quick] [--seeds 20] [--steps 1000]``
(``python -m bench`` runs it as part of ``docs/benchmarks.md``).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench.common import Context, available, pct, pool_map, table, verdict

PROFILES: tuple[str, ...] = ("high", "asymmetric", "low")
LEARNERS: tuple[str, ...] = ("paper", "sparc", "random")
WINDOW = 50
"""Steps in the moving window of the settling criterion."""
SETTLED_RATE = 0.05
"""A window's intervention rate under which the learner counts as settled."""
PRETRAIN_ON: tuple[str, ...] = ("high", "asymmetric")
"""The children a pretrained learner has met before the new ``low`` child, in this order."""
PRETRAIN_SEED_OFFSETS: tuple[int, ...] = (10_000, 20_000)
"""Env seeds of the pretraining children are ``seed + offset``, so they are not the test child."""


# -- one run -------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Task:
    """One seeded session: which child, learner, supervisor, and what to do before and after."""

    profile: str
    learner: str
    seed: int
    steps: int
    auto_steps: int = 0
    """Autonomous steps after the supervised ones (the learner frozen, the proposal runs)."""
    wrong_p: float = 0.0
    """Imperfect supervisor: probability of wanting a wrong action."""
    miss_p: float = 0.0
    """Imperfect supervisor: probability of missing the countdown (the proposal runs)."""
    pretrain_steps: int = 0
    """Supervised steps on each child of ``PRETRAIN_ON`` before this session (same learner)."""
    forget_replay: bool = False
    """After pretraining, empty the learner's replay of past decisions (if it has one): the new
    child starts from the pretrained weights only."""
    as_prior: bool = False
    """After pretraining, call the learner's own ``as_prior()`` (if it has one): its way of
    treating what it learnt on earlier children as prior knowledge for a new child."""

    @property
    def kind(self) -> str:
        """``perfect``, ``imperfect``, ``pretrained``, ``pretrained-weights`` or ``pretrained-prior``."""
        if self.pretrain_steps:
            if self.as_prior:
                return "pretrained-prior"
            return "pretrained-weights" if self.forget_replay else "pretrained"
        return "imperfect" if (self.wrong_p or self.miss_p) else "perfect"


@dataclass(slots=True)
class Outcome:
    """What one run measured."""

    task: Task
    intervened: np.ndarray
    """Per supervised step: the executed action differs from the proposal."""
    wrong: np.ndarray
    """Per supervised step: the proposal differs from what the perfect rule wants."""
    performance: np.ndarray
    """The child's performance before each step and after the last (``steps + 1`` values)."""
    auto: dict[str, float] = field(default_factory=dict)
    """Autonomous phase: ``disagreement``, ``perf_start``, ``perf_end``, ``scripted_end``."""


def run_task(task: Task) -> Outcome:
    """One session: (pretraining,) supervised steps, (autonomous steps and the scripted comparison)."""
    import torch

    from app.engine import Interaction
    from app.learner import make_learner
    from app.sim import ChildEnv, get_profile
    from app.supervisor import ImperfectSupervisor, ScriptedSupervisor

    torch.set_num_threads(1)
    learner = make_learner(task.learner, seed=task.seed)

    for name, offset in zip(PRETRAIN_ON, PRETRAIN_SEED_OFFSETS, strict=True):
        if not task.pretrain_steps:
            break
        p = get_profile(name)
        earlier = Interaction(ChildEnv(p), learner)
        earlier.reset(seed=task.seed + offset)
        teacher = ScriptedSupervisor(p.motivation_threshold, p.engagement_threshold)
        for _ in range(task.pretrain_steps):
            earlier.step(teacher)
    if task.pretrain_steps and task.forget_replay:
        forget_replay(learner)
    if task.pretrain_steps and task.as_prior:
        learner.as_prior()

    profile = get_profile(task.profile)
    env = ChildEnv(profile)
    perfect = ScriptedSupervisor(profile.motivation_threshold, profile.engagement_threshold)
    supervisor: Any = perfect
    if task.kind == "imperfect":
        supervisor = ImperfectSupervisor(perfect, wrong_p=task.wrong_p, miss_p=task.miss_p, seed=task.seed)
    interaction = Interaction(env, learner)
    interaction.reset(seed=task.seed)
    intervened = np.zeros(task.steps, dtype=bool)
    wrong = np.zeros(task.steps, dtype=bool)
    perf = np.zeros(task.steps + 1)
    for i in range(task.steps):
        obs = interaction.observation
        record = interaction.step(supervisor)
        intervened[i] = record.intervened
        wrong[i] = record.proposed_action != perfect.policy(obs)
        perf[i] = record.state[0]
    perf[-1] = float(interaction.observation[0])

    auto: dict[str, float] = {}
    if task.auto_steps:
        saved = env.get_state()
        # The same child and learner carry on, now alone.
        interaction.set_condition("autonomous")
        disagreements = sum(interaction.step(perfect).intervened for _ in range(task.auto_steps))
        auto_end = float(interaction.observation[0])
        env.set_state(saved)  # the scripted supervisor from the very same child state and RNG
        obs = np.asarray(saved["state"], dtype=np.float32)
        for _ in range(task.auto_steps):
            obs, *_ = env.step(perfect.policy(obs))
        auto = {
            "disagreement": disagreements / task.auto_steps,
            "perf_start": float(perf[-1]),
            "perf_end": auto_end,
            "scripted_end": float(obs[0]),
        }
    return Outcome(task, intervened, wrong, perf, auto)


def forget_replay(learner: Any) -> bool:
    """Empty a learner's stored past decisions, keeping its weights; whether it had any."""
    state = learner.state_dict()
    replay = state.get("replay")
    if not isinstance(replay, dict) or "obs" not in replay or "actions" not in replay:
        return False
    state["replay"] = {"obs": replay["obs"][:0], "actions": replay["actions"][:0]}
    learner.load_state_dict(state)
    return True


def _can_forget(learner: Any) -> bool:
    try:
        return forget_replay(learner)
    except (KeyError, TypeError, ValueError, RuntimeError):  # a state layout this bench does not know
        return False


# -- the experiments -----------------------------------------------------------------------------


@dataclass(slots=True)
class Results:
    """Every outcome of one workload benchmark, with the sizes it ran at."""

    seeds: int
    steps: int
    auto_steps: int
    learners: tuple[str, ...]
    outcomes: list[Outcome]
    skipped: dict[str, str] = field(default_factory=dict)
    """Learners that could not be built, with the reason."""

    def runs(self, kind: str, profile: str, learner: str) -> list[Outcome]:
        """The outcomes of one group."""
        return [
            o
            for o in self.outcomes
            if o.task.kind == kind and o.task.profile == profile and o.task.learner == learner
        ]


def measure(
    *,
    seeds: int = 20,
    steps: int = 1000,
    auto_steps: int = 500,
    learners: Sequence[str] = LEARNERS,
    profiles: Sequence[str] = PROFILES,
    jobs: int = 1,
    wrong_p: float = 0.1,
    miss_p: float = 0.1,
) -> Results:
    """Run every experiment of the workload benchmark."""
    from app.learner import make_learner

    names, skipped = available(learners)
    learning = [n for n in names if n != "random"]
    tasks = [Task(p, n, s, steps, auto_steps) for p in profiles for n in names for s in range(seeds)]
    tasks += [
        Task(p, n, s, steps, 0, wrong_p, miss_p) for p in profiles for n in learning for s in range(seeds)
    ]
    if "low" in profiles:
        tasks += [Task("low", n, s, steps, pretrain_steps=steps) for n in learning for s in range(seeds)]
        replaying = [n for n in learning if _can_forget(make_learner(n, seed=0))]
        tasks += [
            Task("low", n, s, steps, pretrain_steps=steps, forget_replay=True)
            for n in replaying
            for s in range(seeds)
        ]
        with_prior = [n for n in learning if callable(getattr(make_learner(n, seed=0), "as_prior", None))]
        tasks += [
            Task("low", n, s, steps, pretrain_steps=steps, as_prior=True)
            for n in with_prior
            for s in range(seeds)
        ]
    # The longest runs first, so that no worker is left with a long one at the end.
    order = sorted(range(len(tasks)), key=lambda i: -(tasks[i].pretrain_steps * 2 + tasks[i].auto_steps))
    by_index = dict(zip(order, pool_map(run_task, [tasks[i] for i in order], jobs=jobs), strict=True))
    return Results(seeds, steps, auto_steps, tuple(names), [by_index[i] for i in range(len(tasks))], skipped)


# -- measures ------------------------------------------------------------------------------------


def settle_step(intervened: np.ndarray, window: int = WINDOW, threshold: float = SETTLED_RATE) -> float:
    """The step after which every ``window``-step window's rate stays under ``threshold``.

    It is the end of the first window from which on no window reaches the threshold; ``inf``
    if even the last window does.
    """
    x = np.asarray(intervened, dtype=float)
    if x.size < window:
        return float("inf")
    rates = np.convolve(x, np.ones(window), "valid") / window  # rates[t]: steps t .. t+window-1
    bad = np.flatnonzero(rates >= threshold)
    if bad.size == 0:
        return float(window)
    if bad[-1] == rates.size - 1:
        return float("inf")
    return float(bad[-1] + 1 + window)


def _rates(runs: list[Outcome], attr: str = "intervened") -> dict[str, float]:
    x = np.stack([getattr(o, attr) for o in runs]).astype(float)
    steps = x.shape[1]
    totals = x.sum(axis=1)
    return {
        "total": float(totals.mean()),
        "total_sd": float(totals.std()),
        "first_100": float(x[:, : min(100, steps)].mean()),
        "first_100_count": float(x[:, : min(100, steps)].sum(axis=1).mean()),
        "first_100_sd": float(x[:, : min(100, steps)].sum(axis=1).std()),
        "last_200": float(x[:, -min(200, steps) :].mean()),
    }


def _settle(runs: list[Outcome]) -> tuple[float, int]:
    values = np.array([settle_step(o.intervened) for o in runs])
    return float(np.median(values)), int(np.isinf(values).sum())


def _perf_end(runs: list[Outcome]) -> tuple[float, float]:
    ends = np.array([o.performance[-1] for o in runs])
    return float(ends.mean()), float(ends.std())


def summary(results: Results) -> dict[str, Any]:
    """The figures of every table, keyed for tests and for the report."""
    out: dict[str, Any] = {"grid": {}, "imperfect": {}, "pretrained": {}, "autonomous": {}}
    profiles = sorted({o.task.profile for o in results.outcomes}, key=PROFILES.index)
    for p in profiles:
        for n in results.learners:
            runs = results.runs("perfect", p, n)
            if not runs:
                continue
            settle, never = _settle(runs)
            perf, perf_sd = _perf_end(runs)
            out["grid"][p, n] = {
                **_rates(runs),
                "settle_median": settle,
                "never_settled": never,
                "runs": len(runs),
                "perf_start": float(np.mean([o.performance[0] for o in runs])),
                "perf_end": perf,
                "perf_end_sd": perf_sd,
            }
            if runs[0].auto:
                a = {k: float(np.mean([o.auto[k] for o in runs])) for k in runs[0].auto}
                out["autonomous"][p, n] = a
            imperfect = results.runs("imperfect", p, n)
            if imperfect:
                perf_i, _ = _perf_end(imperfect)
                out["imperfect"][p, n] = {
                    "interventions": _rates(imperfect),
                    "wrong": _rates(imperfect, "wrong"),
                    "wrong_perfect": _rates(runs, "wrong"),
                    "perf_end": perf_i,
                    "perf_end_perfect": perf,
                }
    for n in results.learners:
        pre = results.runs("pretrained", "low", n)
        scratch = results.runs("perfect", "low", n)
        weights = results.runs("pretrained-weights", "low", n)
        if pre and scratch:
            out["pretrained"][n] = {"scratch": _rates(scratch), "pretrained": _rates(pre)}
            if weights:
                out["pretrained"][n]["weights only"] = _rates(weights)
            prior = results.runs("pretrained-prior", "low", n)
            if prior:
                out["pretrained"][n]["as prior"] = _rates(prior)
    return out


# -- the report ----------------------------------------------------------------------------------


def _settle_text(median: float, never: int, runs: int) -> str:
    text = "never" if not np.isfinite(median) else f"{median:.0f}"
    return text + (f" ({never}/{runs} never)" if never else "")


def report(results: Results, ctx: Context) -> str:
    """The workload section of ``docs/benchmarks.md`` (Markdown), its figures written."""
    s = summary(results)
    r = results
    lines: list[str] = []
    lines.append(
        f"{r.seeds} seeds × {r.steps} steps per profile and learner, supervised by the scripted, omniscient "
        "supervisor (`ScriptedSupervisor` with the child's own thresholds); env and learner seeded "
        "with the run's seed, as in `sparc simulate`. *Settled*: the step after which the "
        f"intervention rate over every {WINDOW}-step window stays under {SETTLED_RATE:.0%} (median over "
        "seeds). Performance is the child's after the last step (mean ± sd)."
    )
    if r.skipped:
        lines.append("")
        lines.append(
            "Not measured (the learner could not be built in this run): "
            + "; ".join(f"`{k}` ({v})" for k, v in r.skipped.items())
        )
    lines.append("")
    rows = []
    for (p, n), g in s["grid"].items():
        rows.append(
            (
                p,
                n,
                f"{g['total']:.1f} ± {g['total_sd']:.1f}",
                pct(g["first_100"]),
                pct(g["last_200"], 2),
                _settle_text(g["settle_median"], g["never_settled"], g["runs"]),
                f"{g['perf_start']:.2f} → {g['perf_end']:.2f} ± {g['perf_end_sd']:.2f}",
            )
        )
    lines.append(
        table(
            (
                "profile",
                "learner",
                "interventions",
                "rate, first 100",
                "rate, last 200",
                "settled at step",
                "performance",
            ),
            rows,
            "llrrrrr",
        )
    )
    lines.append("")
    lines.append(f"![intervention rate over steps](img/{figure_rates(r, ctx).name})")

    # Targets
    lines.append("")
    lines.append("Targets for the `sparc` learner:")
    lines.append("")
    target_rows = []
    for p in PROFILES:
        g = s["grid"].get((p, "sparc"))
        rnd = s["grid"].get((p, "random"))
        if g is None:
            target_rows.append((p, "not measured", "", "not measured", ""))
            continue
        ratio = rnd["total"] / g["total"] if rnd and g["total"] > 0 else float("inf")
        target_rows.append(
            (
                p,
                pct(g["last_200"], 2),
                verdict(g["last_200"] <= 0.01),
                f"{ratio:.1f}×" if np.isfinite(ratio) else "∞ (no interventions)",
                verdict(ratio >= 10) if rnd else "no random run",
            )
        )
    lines.append(
        table(
            ("profile", "last-200 rate (≤ 1%)", "", "random ÷ sparc interventions (≥ 10×)", ""),
            target_rows,
            "lrlrl",
        )
    )

    if s["pretrained"]:
        lines.append("")
        lines.append("### A pretrained learner on a new child")
        lines.append("")
        lines.append(
            f"Each seed's learner is first supervised for {r.steps} steps on a `high` child, then "
            f"{r.steps} on an `asymmetric` one (other env seeds), and carries on, weights, optimiser and "
            "data as they are, with a new `low` child (the same env seed as the from-scratch run), "
            "so it must unlearn that 0.6 is enough motivation and engagement. For a learner that "
            "keeps its past decisions (`sparc`), a third start keeps the pretrained weights but "
            "empties that replay, and a fourth calls the learner's own `as_prior()` (if it has one) "
            f"before the new child. Mean ± sd over {r.seeds} seeds:"
        )
        lines.append("")
        rows = []
        labels = {
            "scratch": "from scratch",
            "pretrained": "pretrained (as it is)",
            "weights only": "pretrained, replay emptied (weights only)",
            "as prior": "pretrained, then the learner's own `as_prior()`",
        }
        for n, g in s["pretrained"].items():
            for key, label in labels.items():
                if key not in g:
                    continue
                x = g[key]
                rows.append(
                    (
                        n,
                        label,
                        f"{x['first_100_count']:.1f} ± {x['first_100_sd']:.1f}",
                        f"{x['total']:.1f} ± {x['total_sd']:.1f}",
                        pct(x["last_200"], 2),
                    )
                )
        lines.append(
            table(("learner", "start", "interventions, first 100", "total", "rate, last 200"), rows, "llrrr")
        )
        lines.append("")
        lines.append(f"![pretrained vs scratch](img/{figure_pretrained(r, ctx).name})")

    if s["imperfect"]:
        lines.append("")
        lines.append("### An imperfect supervisor")
        lines.append("")
        lines.append(
            "`ImperfectSupervisor(base, wrong_p=0.1, miss_p=0.1, seed=seed)`: one decision in ten wants a "
            "wrong action, one in ten misses the countdown (the proposal runs). *Interventions* are "
            "what the supervisor did (executed ≠ proposed); *wrong proposals* count the proposals "
            "that differ from the perfect rule, which is what the learner has actually learnt."
        )
        lines.append("")
        rows = []
        for (p, n), g in s["imperfect"].items():
            rows.append(
                (
                    p,
                    n,
                    f"{g['interventions']['total']:.1f}",
                    pct(g["wrong_perfect"]["last_200"], 2),
                    pct(g["wrong"]["last_200"], 2),
                    f"{g['perf_end_perfect']:.2f}",
                    f"{g['perf_end']:.2f}",
                )
            )
        lines.append(
            table(
                (
                    "profile",
                    "learner",
                    "interventions (imperfect)",
                    "wrong proposals, last 200: perfect sup.",
                    "imperfect sup.",
                    "performance: perfect sup.",
                    "imperfect sup.",
                ),
                rows,
                "llrrrrr",
            )
        )
        lines.append("")
        lines.append(f"![imperfect supervisor](img/{figure_imperfect(r, ctx).name})")

    if s["autonomous"]:
        lines.append("")
        lines.append("### Alone after the session")
        lines.append("")
        lines.append(
            f"After its {r.steps} supervised steps each learner carries on alone for {r.auto_steps} steps "
            "with the same child (condition `autonomous`: its proposal runs, it learns nothing more). "
            "*Scripted* is the scripted supervisor acting on its own from the very same child state "
            "and random stream. Mean over seeds."
        )
        lines.append("")
        rows = []
        for (p, n), a in s["autonomous"].items():
            gain_l = a["perf_end"] - a["perf_start"]
            gain_s = a["scripted_end"] - a["perf_start"]
            rows.append(
                (
                    p,
                    n,
                    pct(a["disagreement"], 2),
                    f"{a['perf_start']:.3f}",
                    f"{a['perf_end']:.3f}",
                    f"{a['scripted_end']:.3f}",
                    f"{gain_l / gain_s:.2f}" if abs(gain_s) > 1e-9 else "n/a",
                )
            )
        lines.append(
            table(
                (
                    "profile",
                    "learner",
                    "disagrees with the rule",
                    f"performance at {r.steps}",
                    f"+{r.auto_steps}, learner alone",
                    f"+{r.auto_steps}, scripted",
                    "gain ÷ scripted gain",
                ),
                rows,
                "llrrrrr",
            )
        )
    return "\n".join(lines)


# -- figures -------------------------------------------------------------------------------------

COLOURS = {"paper": "#1f77b4", "sparc": "#d62728", "random": "#7f7f7f"}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _moving(x: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Trailing moving average over the last ``window`` steps (shorter at the start)."""
    c = np.cumsum(np.insert(x.astype(float), 0, 0.0, axis=-1), axis=-1)
    n = np.minimum(np.arange(1, x.shape[-1] + 1), window)
    idx = np.arange(1, x.shape[-1] + 1)
    return (c[..., idx] - c[..., idx - n]) / n


def figure_rates(results: Results, ctx: Context):
    """Intervention rate over steps, per profile and learner (full scale and a 0-10% zoom)."""
    plt = _plt()
    fig, axes = plt.subplots(2, len(PROFILES), figsize=(13, 6.2), sharex=True, squeeze=False)
    for col, p in enumerate(PROFILES):
        for n in results.learners:
            runs = results.runs("perfect", p, n)
            if not runs:
                continue
            m = _moving(np.stack([o.intervened for o in runs])).mean(axis=0)
            x = np.arange(1, m.size + 1)
            for row in (0, 1):
                axes[row, col].plot(x, m, color=COLOURS.get(n), label=n, lw=1.5)
        axes[0, col].set_title(f"{p} child")
        axes[0, col].set_ylim(0, 1)
        axes[1, col].set_ylim(0, 0.1)
        axes[1, col].axhline(0.01, color="k", lw=0.8, ls=":")
        axes[1, col].set_xlabel("step")
    axes[0, 0].set_ylabel(f"intervention rate\n({WINDOW}-step window, mean of seeds)")
    axes[1, 0].set_ylabel("the same, 0-10%\n(dotted: 1% target)")
    axes[0, 0].legend(loc="upper right")
    fig.suptitle(f"Interventions of the scripted supervisor, {results.seeds} seeds")
    fig.tight_layout()
    path = ctx.img("workload-rate")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_pretrained(results: Results, ctx: Context):
    """Cumulative interventions on the new ``low`` child: from scratch vs pretrained."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for n in results.learners:
        for kind, style, what in (
            ("perfect", "-", "from scratch"),
            ("pretrained", "--", "pretrained on high + asymmetric"),
            ("pretrained-weights", ":", "pretrained, replay emptied"),
            ("pretrained-prior", "-.", "pretrained, as_prior()"),
        ):
            runs = results.runs(kind, "low", n)
            if not runs:
                continue
            c = np.cumsum(np.stack([o.intervened for o in runs]), axis=1).mean(axis=0)[:300]
            label = f"{n}, {what}"
            ax.plot(np.arange(1, c.size + 1), c, style, color=COLOURS.get(n), label=label)
    ax.set_xlabel("step with the new low child")
    ax.set_ylabel("cumulative interventions (mean of seeds)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = ctx.img("workload-pretrained")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_imperfect(results: Results, ctx: Context):
    """Rate of proposals that differ from the perfect rule: perfect vs imperfect supervisor."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(PROFILES), figsize=(13, 3.6), sharey=True, squeeze=False)
    for col, p in enumerate(PROFILES):
        ax = axes[0, col]
        for n in results.learners:
            for kind, style in (("perfect", "-"), ("imperfect", "--")):
                runs = results.runs(kind, p, n)
                if not runs or n == "random":
                    continue
                m = _moving(np.stack([o.wrong for o in runs])).mean(axis=0)
                ax.plot(np.arange(1, m.size + 1), m, style, color=COLOURS.get(n), label=f"{n}, {kind}")
        ax.set_title(f"{p} child")
        ax.set_ylim(0, 0.5)
        ax.set_xlabel("step")
    axes[0, 0].set_ylabel("proposals ≠ perfect rule\n(50-step window)")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    path = ctx.img("workload-imperfect")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- entry point ---------------------------------------------------------------------------------


def run(ctx: Context, *, seeds: int | None = None, steps: int | None = None) -> str:
    """Measure at the run's sizes and return the section."""
    if ctx.quick:
        seeds, steps, auto = seeds or 2, steps or 120, 40
    else:
        seeds, steps, auto = seeds or 20, steps or 1000, 500
    results = measure(seeds=seeds, steps=steps, auto_steps=auto, jobs=ctx.n_jobs)
    return report(results, ctx)


def main(argv: Sequence[str] | None = None) -> None:
    """Print the workload section (figures under ``--img``)."""
    from pathlib import Path

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke run)")
    parser.add_argument("--seeds", type=int)
    parser.add_argument("--steps", type=int)
    parser.add_argument("--jobs", type=int)
    parser.add_argument("--img", type=Path, default=Context().img_dir)
    args = parser.parse_args(argv)
    ctx = Context(quick=args.quick, img_dir=args.img, jobs=args.jobs)
    print(run(ctx, seeds=args.seeds, steps=args.steps))


if __name__ == "__main__":
    main()
