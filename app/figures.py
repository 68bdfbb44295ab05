"""Figures like the paper's: figure 5 (many seeds, per condition) and figure 4 (one run's window)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # no screen on our machines; must precede pyplot
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.patches import Patch

from app.domain import ACTION_NAMES, STATE_NAMES, SessionSpec
from app.experiment import RunResult, group_results
from app.learner.base import Learner
from app.sessions.coaching import CoachedStep, policy, state_grid

ACTION_COLOURS = ("#1b9e77", "#7570b3", "#d95f02")  # encouragement, waving, proposition
STATE_COLOURS = ("#222222", "#7570b3", "#1b9e77")  # performance, engagement, motivation
INTERVENTION_COLOUR = "#d62728"


def _band(ax, x, runs: np.ndarray, colour: str, label: str, style: str = "-") -> None:
    mean = runs.mean(axis=0)
    lo, hi = np.percentile(runs, [10, 90], axis=0)
    ax.plot(x, mean, style, color=colour, label=label, lw=1.6)
    ax.fill_between(x, lo, hi, color=colour, alpha=0.18, lw=0)


def figure5(results: Sequence[RunResult], path: Path) -> Path:
    """Per group: cumulative proposals by action and interventions, and the child's performance."""
    groups = group_results(results)
    n = len(groups)
    fig, axes = plt.subplots(2, n, figsize=(4.2 * n, 6.4), sharex=True, squeeze=False)
    for col, (label, runs) in enumerate(groups.items()):
        steps = len(runs[0].records)
        x = np.arange(1, steps + 1)
        proposed = np.stack([r.column("proposed_action") for r in runs])
        intervened = np.stack([r.column("intervened").astype(float) for r in runs])
        perf = np.stack([[rec.state_after[0] for rec in r.records] for r in runs])
        ax = axes[0, col]
        for a, name in enumerate(ACTION_NAMES):
            _band(ax, x, np.cumsum(proposed == a, axis=1), ACTION_COLOURS[a], f"proposed {name}")
        _band(ax, x, np.cumsum(intervened, axis=1), INTERVENTION_COLOUR, "interventions", "--")
        condition, profile, learner = label.split("/")
        ax.set_title(f"{profile} child · {learner}\n{condition}, {len(runs)} seeds", fontsize=10)
        ax.grid(alpha=0.3)
        if col == 0:
            ax.set_ylabel("cumulative count")
        ax = axes[1, col]
        _band(ax, x, perf, STATE_COLOURS[0], "performance")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.set_xlabel("step")
        if col == 0:
            ax.set_ylabel("child performance")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, frameon=False, fontsize=9)
    fig.suptitle("Suggested actions, supervisor interventions and child performance (mean, 10–90 % band)")
    fig.tight_layout(rect=(0, 0.05, 1, 0.95))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure4(result: RunResult, path: Path, start: int = 100, stop: int = 150) -> Path:
    """One run's window: the child's state, the learner's outputs, interventions and executed actions."""
    records = result.records
    start = max(0, min(start, len(records) - 1))
    stop = max(start + 1, min(stop, len(records)))
    window = records[start:stop]
    x = np.array([r.step for r in window])
    states = np.array([r.state for r in window])
    scores = np.array([r.scores for r in window])
    executed = np.array([r.executed_action for r in window])
    interventions = x[np.array([r.intervened for r in window], dtype=bool)]

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for i, name in enumerate(STATE_NAMES):
        top.plot(x, states[:, i], color=STATE_COLOURS[i], label=name, lw=1.6)
    p = result.spec.profile
    top.axhline(p.motivation_threshold, color=STATE_COLOURS[2], ls=":", lw=1, label="motivation threshold")
    top.axhline(p.engagement_threshold, color=STATE_COLOURS[1], ls=":", lw=1, label="engagement threshold")
    top.set_ylim(0, 1.02)
    top.set_ylabel("child state")
    for ax in (top, bottom):
        for s in interventions:
            ax.axvline(s, color=INTERVENTION_COLOUR, lw=0.9, alpha=0.7)
        ax.grid(alpha=0.3)
    for a, name in enumerate(ACTION_NAMES):
        bottom.plot(x, scores[:, a], color=ACTION_COLOURS[a], label=name, lw=1.4)
        picked = executed == a
        bottom.plot(x[picked], scores[picked, a], "x", color=ACTION_COLOURS[a], ms=8, mew=2)
    bottom.set_ylabel("learner output per action")
    bottom.set_xlabel("step  (red lines: interventions; crosses: executed action)")
    top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    bottom.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    s = result.spec
    fig.suptitle(
        f"Steps {start}–{stop - 1} of one run: {s.profile.name} child, {s.learner} learner, seed {s.seed}"
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


QUALITY_MARKERS = {
    "accepted_wrong": ("x", "accepted a wrong proposal"),
    "overrode_right": ("o", "overrode a right one"),
    "chose_wrong": ("s", "chose another wrong action"),
}


def _mark_wrong_decisions(ax: Any, coached: Sequence[CoachedStep]) -> None:
    for kind, (marker, label) in QUALITY_MARKERS.items():
        wrong = [s.record.state for s in coached if s.quality.value == kind]
        if wrong:
            e, m = [w[1] for w in wrong], [w[2] for w in wrong]
            paint: dict[str, Any] = (
                {"c": "#111111"} if marker == "x" else {"facecolors": "none", "edgecolors": "#111111"}
            )
            ax.scatter(e, m, marker=marker, s=36, linewidths=1.2, label=f"{label} ({len(wrong)})", **paint)


def policy_map(coached: Sequence[CoachedStep], spec: SessionSpec, learner: Learner, path: Path) -> Path:
    """What the trainee taught the robot: the learner's final policy over engagement x motivation.

    Performance is held at the session's mean; the child's true thresholds are drawn on it and
    the trainee's wrong decisions are marked where they were taken.
    """
    n = 81
    performance = float(np.mean([s.record.state[0] for s in coached])) if coached else 0.5
    states = state_grid(performance, n)
    actions = policy(learner, states).reshape(n, n)  # [engagement index, motivation index]
    cmap = ListedColormap(ACTION_COLOURS)
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    ax.imshow(actions.T, origin="lower", extent=(0, 1, 0, 1), cmap=cmap, vmin=-0.5, vmax=2.5, alpha=0.55)
    if not spec.observed:  # a real child's thresholds are not known: only what the robot learnt
        m_threshold, e_threshold = spec.thresholds
        ax.axhline(m_threshold, color="#222222", ls="--", lw=1.4)
        ax.axvline(e_threshold, color="#222222", ls="--", lw=1.4)
        ax.text(0.01, m_threshold + 0.01, f"child's motivation threshold {m_threshold:g}", fontsize=8)
        ax.text(e_threshold + 0.01, 0.02, f"engagement threshold {e_threshold:g}", fontsize=8, rotation=90)
        _mark_wrong_decisions(ax, coached)
    handles = [
        Patch(color=c, alpha=0.55, label=f"robot proposes {a}")
        for a, c in zip(ACTION_NAMES, ACTION_COLOURS, strict=True)
    ]
    extra, labels = ax.get_legend_handles_labels()
    ax.legend(
        handles=handles + extra,
        labels=[h.get_label() for h in handles] + labels,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        frameon=False,
    )
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("engagement")
    ax.set_ylabel("motivation")
    ax.set_title(f"What the robot learnt (performance {performance:.2f})", fontsize=10)
    fig.text(
        0.01,
        0.01,
        "An observed child: no thresholds are known, nothing is judged right or wrong."
        if spec.observed
        else "Thresholds and right/wrong come from the simulated child; a real child has no such rule.",
        fontsize=7,
        color="#555555",
    )
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
