"""Headless speed: steps per second of one session per learner, the default ``sparc simulate`` run,
and, in the same run, a plain-numpy 3-9-3 step as the floor for per-step overhead.

Run: ``.venv/bin/python -m bench.headless [--quick]``
(``python -m bench`` runs it as part of ``docs/benchmarks.md``).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bench.common import ROOT, Context, available, best_of, fmt, profile_text, table, verdict

LEARNERS: tuple[str, ...] = ("paper", "sparc", "random")
PROFILE = "high"


# ---------------------------------------------------------------------------------------------
# The floor: the paper's step in plain numpy
# ---------------------------------------------------------------------------------------------


class NumpyPaperStep:
    """The paper's step with nothing around it: a 3-9-3 tanh MLP's forward pass, winner-takes-all,
    the scripted rule, the child's step (the same equations as ``ChildEnv``) and one SGD step.

    Scalars are Python floats and the MLP numpy arrays: this is what the arithmetic costs in
    CPython with numpy, without torch, gymnasium, the engine's records or any validation.
    """

    def __init__(self, seed: int = 0, *, thresholds: tuple[float, float] = (0.6, 0.6)) -> None:
        from app.learner.paper import PaperConfig

        config = PaperConfig()  # the paper learner's own choices: step size, centred inputs
        self.lr, self.centre = float(config.learning_rate), bool(config.centre_inputs)
        self.rng = np.random.default_rng(seed)
        b1, b2 = 1 / math.sqrt(3), 1 / math.sqrt(9)
        self.w1 = self.rng.uniform(-b1, b1, (9, 3))
        self.c1 = self.rng.uniform(-b1, b1, 9)
        self.w2 = self.rng.uniform(-b2, b2, (3, 9))
        self.c2 = self.rng.uniform(-b2, b2, 3)
        self.m_th, self.e_th = thresholds
        self.state = [0.3, float(self.rng.uniform(0.3, 0.9)), float(self.rng.uniform(0.3, 0.9))]
        self.targets = [np.where(np.arange(3) == a, 1.0, -1.0) for a in range(3)]

    def step(self) -> bool:
        """One step; whether the rule overrode the proposal."""
        p, e, m = self.state
        x = np.array(self.state)
        if self.centre:
            x = 2.0 * x - 1.0
        h = np.tanh(self.w1 @ x + self.c1)
        y = np.tanh(self.w2 @ h + self.c2)
        proposed = int(y.argmax())
        action = 0 if m < self.m_th else (1 if e < self.e_th else 2)
        rng = self.rng
        if action == 2:
            rate = max(0.0, rng.normal(0.01, 0.004))
            p = p + rate * (1 - p) if (m >= self.m_th and e >= self.e_th) else p - rate * p
        elif action == 0:
            m += rng.normal(0.12, 0.04)
        else:
            e += rng.normal(0.12, 0.04)
        e -= max(0.0, rng.normal(0.05, 0.015))
        m -= max(0.0, rng.normal(0.05, 0.015))
        self.state = [min(1.0, max(0.0, v)) for v in (p, e, m)]
        # One SGD step on the MSE to the paper's targets.
        dz2 = (y - self.targets[action]) * (1 - y * y)
        dz1 = (self.w2.T @ dz2) * (1 - h * h)
        k = -self.lr * 2 / 3
        self.w2 += k * np.outer(dz2, h)
        self.c2 += k * dz2
        self.w1 += k * np.outer(dz1, x)
        self.c1 += k * dz1
        return proposed != action


def numpy_floor_speed(steps: int, repeats: int = 3) -> tuple[float, list[float]]:
    """Steps per second of :class:`NumpyPaperStep` (median of ``repeats``) and each repeat's."""

    def once() -> None:
        s = NumpyPaperStep(0)
        for _ in range(steps):
            s.step()

    once()  # warm-up
    median, times = best_of(once, repeats)
    return steps / median, [steps / t for t in times]


# ---------------------------------------------------------------------------------------------
# One session per learner
# ---------------------------------------------------------------------------------------------


def _session(learner_name: str, seed: int = 0) -> tuple[Any, Any]:
    from app.engine import Interaction
    from app.learner import make_learner
    from app.sim import ChildEnv, get_profile
    from app.supervisor import ScriptedSupervisor

    p = get_profile(PROFILE)
    interaction = Interaction(ChildEnv(p), make_learner(learner_name, seed=seed))
    interaction.reset(seed=seed)
    return interaction, ScriptedSupervisor(p.motivation_threshold, p.engagement_threshold)


def session_speed(learner_name: str, steps: int, repeats: int = 3) -> tuple[float, list[float]]:
    """Steps per second of one fresh supervised session of ``steps`` steps, through the engine."""
    import torch

    torch.set_num_threads(1)

    def once() -> None:
        interaction, sup = _session(learner_name)
        for _ in range(steps):
            interaction.step(sup)

    interaction, sup = _session(learner_name)
    for _ in range(min(50, steps)):  # warm-up: first calls of torch ops allocate
        interaction.step(sup)
    median, times = best_of(once, repeats)
    return steps / median, [steps / t for t in times]


@dataclass(slots=True)
class Breakdown:
    """Mean microseconds per step in each part of the step (engine: the rest of ``Interaction``)."""

    propose: float
    supervisor: float
    env: float
    learn: float
    total: float

    @property
    def engine(self) -> float:
        """What the engine adds: the step through ``Interaction`` minus its parts."""
        return max(0.0, self.total - self.propose - self.supervisor - self.env - self.learn)


def breakdown(learner_name: str, steps: int) -> Breakdown:
    """Time each part of the step separately, then the same steps through ``Interaction.step``."""
    import torch

    torch.set_num_threads(1)
    clock = time.perf_counter
    interaction, sup = _session(learner_name)
    for _ in range(min(50, steps)):  # warm-up, as in session_speed
        interaction.step(sup)
    env, learner = interaction.env, interaction.learner
    obs = interaction.observation
    t = np.zeros(4)
    for _ in range(steps):
        t0 = clock()
        proposal = learner.propose(obs)
        t1 = clock()
        action = sup(obs, proposal.action)
        t2 = clock()
        nxt, *_ = env.step(action)
        t3 = clock()
        learner.learn(obs, action)
        t4 = clock()
        t += (t1 - t0, t2 - t1, t3 - t2, t4 - t3)
        obs = np.asarray(nxt, dtype=np.float32)
    interaction, sup = _session(learner_name)
    for _ in range(min(50, steps)):
        interaction.step(sup)
    start = clock()
    for _ in range(steps):
        interaction.step(sup)
    total = clock() - start
    us = t / steps * 1e6
    return Breakdown(float(us[0]), float(us[1]), float(us[2]), float(us[3]), total / steps * 1e6)


# ---------------------------------------------------------------------------------------------
# The default `sparc simulate` run
# ---------------------------------------------------------------------------------------------


@dataclass(slots=True)
class CliRun:
    """One ``sparc simulate`` subprocess."""

    args: list[str]
    wall_s: float
    simulate_s: float | None
    """The time the CLI itself reports for the runs (its pool), without start-up and outputs."""
    steps: int | None
    returncode: int
    stderr: str = field(repr=False, default="")


def sparc_cli() -> list[str]:
    """The ``sparc`` command of this venv (``python -m app`` if the script is missing)."""
    script = Path(sys.executable).with_name("sparc")
    return [str(script)] if script.exists() else [sys.executable, "-m", "app"]


def simulate_cli(extra: Sequence[str] = ()) -> CliRun:
    """Run ``sparc simulate --out <tmp> -q [extra]`` and time it from outside."""
    with tempfile.TemporaryDirectory(prefix="sparc-bench-") as tmp:
        args = [*sparc_cli(), "simulate", "--out", tmp, "-q", *extra]
        start = time.perf_counter()
        proc = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, env=os.environ.copy())
        wall = time.perf_counter() - start
    m = re.search(r"([\d,]+) steps in ([\d.]+) s", proc.stdout)
    steps = int(m.group(1).replace(",", "")) if m else None
    sim = float(m.group(2)) if m else None
    shown = [a if not a.startswith("/tmp") and "sparc-bench-" not in a else "<tmp>" for a in args]
    shown[0] = Path(shown[0]).name if shown[0].endswith("sparc") else shown[0]
    return CliRun(shown, wall, sim, steps, proc.returncode, proc.stderr[-2000:])


# ---------------------------------------------------------------------------------------------
# The section
# ---------------------------------------------------------------------------------------------


def profile_cli(extra: Sequence[str], *, limit: int = 45) -> str:
    """pyinstrument over a ``sparc simulate`` process (the main process: start-up, pool, outputs)."""
    with tempfile.TemporaryDirectory(prefix="sparc-bench-") as tmp:
        args = [sys.executable, "-m", "pyinstrument", "-r", "text", "--no-color", "--unicode"]
        args += ["-m", "app", "simulate", "--out", tmp, "-q", *extra]
        proc = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    lines = proc.stdout.splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.startswith("Program:")), None)
    if proc.returncode != 0 or start is None:
        return f"(pyinstrument failed: {proc.stderr.strip()[-300:]})"
    tree = [ln for ln in lines[start + 1 :] if ln.strip() and not ln.startswith("To view")]
    return "\n".join(tree[:limit])


def _profile_session(learner_name: str, steps: int) -> Callable[[], None]:
    def go() -> None:
        interaction, sup = _session(learner_name)
        for _ in range(steps):
            interaction.step(sup)

    return go


def run(ctx: Context) -> str:
    """Measure and return the headless section."""
    steps = 300 if ctx.quick else 3000
    sparc_steps = 150 if ctx.quick else 1000  # it retrains on its replay each step: slower
    repeats = 1 if ctx.quick else 3
    names, skipped = available(LEARNERS)

    floor, floor_all = numpy_floor_speed(steps, repeats)
    speeds: dict[str, tuple[float, list[float], int]] = {}
    parts: dict[str, Breakdown] = {}
    for name in names:
        n = sparc_steps if name == "sparc" else steps
        rate, rates = session_speed(name, n, repeats)
        speeds[name] = (rate, rates, n)
        parts[name] = breakdown(name, n)
    floor_again, _ = numpy_floor_speed(steps, repeats)  # once more: the machine may have changed pace

    sim_extra = ["--seeds", "2", "--steps", "100"] if ctx.quick else []
    default = simulate_cli(sim_extra)
    fixed = simulate_cli(["--seeds", "1", "--steps", "1", "--profile", "high", "--no-baseline"])

    lines: list[str] = []
    lines.append(
        f"One supervised session on the `{PROFILE}` child in this process (`torch.set_num_threads(1)`), "
        f"through `Interaction.step` with the scripted supervisor: {steps:,} steps "
        f"({sparc_steps:,} for `sparc`), after a 50-step warm-up; the median of {repeats} fresh "
        "sessions. The floor is `bench.headless.NumpyPaperStep`: the same 3-9-3 forward pass, "
        "winner-takes-all, scripted rule, child step and SGD step in plain numpy, measured in the "
        "same run before and after the learners."
    )
    if skipped:
        lines.append("")
        lines.append("Not measured: " + "; ".join(f"`{k}` ({v})" for k, v in skipped.items()))
    lines.append("")
    floor_mid = (floor + floor_again) / 2
    rows = [
        (
            "numpy floor (3-9-3 step)",
            fmt(floor_mid, 0),
            f"{1e6 / floor_mid:.0f}",
            "1.0×",
            " / ".join(fmt(v, 0) for v in [*floor_all, floor_again]),
        )
    ]
    for name, (rate, rates, _n) in speeds.items():
        rows.append(
            (
                f"`{name}` session",
                fmt(rate, 0),
                f"{1e6 / rate:.0f}",
                f"{floor_mid / rate:.1f}×",
                " / ".join(fmt(v, 0) for v in rates),
            )
        )
    lines.append(table(("", "steps/s", "µs/step", "time ÷ floor", "each repeat (steps/s)"), rows))
    lines.append("")
    lines.append(
        "Where a step's time goes (µs per step, each part timed on its own; *engine* is "
        "`Interaction.step` minus the parts: proposal caching, the record, type conversions):"
    )
    lines.append("")
    rows = [
        (
            f"`{name}`",
            f"{b.propose:.0f}",
            f"{b.learn:.0f}",
            f"{b.env:.0f}",
            f"{b.supervisor:.1f}",
            f"{b.engine:.0f}",
            f"{b.total:.0f}",
        )
        for name, b in parts.items()
    ]
    lines.append(table(("learner", "propose", "learn", "child env", "supervisor", "engine", "total"), rows))

    lines.append("")
    lines.append("The default `sparc simulate` run, as a subprocess, timed from outside:")
    lines.append("")
    rows = []
    for label, r in (("default run", default), ("start-up only (1 run × 1 step)", fixed)):
        rows.append(
            (
                label,
                f"`{' '.join(r.args)}`",
                fmt(r.steps, 0) if r.steps is not None else "n/a",
                fmt(r.wall_s, 1) if r.returncode == 0 else f"failed ({r.returncode})",
                fmt(r.simulate_s, 1),
                fmt(r.steps / r.simulate_s, 0) if r.steps and r.simulate_s else "n/a",
            )
        )
    lines.append(
        table(
            ("", "command", "steps", "wall time (s)", "of which the runs (s)", "steps/s in the runs"),
            rows,
            "llrrrr",
        )
    )
    for r in (default, fixed):
        if r.returncode != 0:
            lines.append("")
            lines.append(f"`{' '.join(r.args)}` failed:\n\n```\n{r.stderr.strip()[-1500:]}\n```")

    lines.append("")
    lines.append("Targets:")
    lines.append("")
    rows = []
    if "paper" in speeds:
        rows.append(
            (
                "one `paper` session ≥ 3,000 steps/s",
                fmt(speeds["paper"][0], 0),
                verdict(speeds["paper"][0] >= 3000),
            )
        )
    if not ctx.quick and default.returncode == 0:
        rows.append(
            ("default `sparc simulate` ≤ 30 s", f"{default.wall_s:.1f} s", verdict(default.wall_s <= 30))
        )
    elif ctx.quick:
        rows.append(("default `sparc simulate` ≤ 30 s", "not run (quick)", ""))
    lines.append(table(("target", "measured", ""), rows, "lrl"))

    if ctx.profile:
        lines.append("")
        lines.append(
            "pyinstrument over the start-up-only `sparc simulate` (the main process: imports, the "
            "pool, the CSV and the two figures):"
        )
        lines.append("")
        lines.append("```")
        lines.append(profile_cli(["--seeds", "1", "--steps", "1", "--profile", "high", "--no-baseline"]))
        lines.append("```")
        lines.append("")
        lines.append("pyinstrument over one session per learner (the top of the call tree):")
        for name in names:
            n = (sparc_steps if name == "sparc" else steps) // (1 if ctx.quick else 2)
            lines.append("")
            lines.append(f"`{name}`, {n} steps:")
            lines.append("")
            lines.append("```")
            lines.append(profile_text(_profile_session(name, n)))
            lines.append("```")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    """Print the headless section."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke run)")
    parser.add_argument("--no-profile", action="store_true")
    args = parser.parse_args(argv)
    print(run(Context(quick=args.quick, profile=not args.no_profile)))


if __name__ == "__main__":
    main()
