"""The ``assist`` part of ``docs/benchmarks.md``: the figures of ``bench.assist``, as Markdown."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from bench.assist import (
    ASK_ABOVE,
    CONFIRM_BELOW,
    EXCLUSION_MODES,
    FIXED_S,
    PROFILES,
    RUBBER_STAMP_MS,
    WALK_AWAY_AT,
    WARNING_VARIANTS,
    Outcome,
    Results,
    mean_window,
    variant_name,
)
from bench.common import Context, fmt, pct, table, verdict


def window_figures(outcomes: Sequence[Outcome]) -> dict[str, float]:
    """Per 1000 steps (mean and sd over runs) and pooled: what each policy cost and saved."""
    per_run = np.array([o.slow_wrong.sum() * 1000 / o.slow_wrong.size for o in outcomes])
    busy = np.array([o.busy_s.sum() * 1000 / o.busy_s.size / 60 for o in outcomes])
    window = np.concatenate([o.window for o in outcomes])
    wrong = np.concatenate([o.wrong for o in outcomes]).astype(bool)
    last = np.array([o.wrong[-min(200, o.wrong.size) :].mean() for o in outcomes])
    return {
        "mean_window": mean_window(outcomes),
        "slow_wrong": float(per_run.mean()),
        "slow_wrong_sd": float(per_run.std()),
        "busy_min": float(busy.mean()),
        "window_wrong": float(np.nanmean(window[wrong])),
        "window_right": float(np.nanmean(window[~wrong])),
        "waited": float(np.isnan(window).mean()),
        "wrong_last_200": float(last.mean()),
    }


def _ratio(f: dict[str, float]) -> str:
    return f"{f['window_wrong']:.2f} / {f['window_right']:.2f} ({f['window_wrong'] / f['window_right']:.2f}×)"


def precision_recall(outcomes: Sequence[Outcome], name: str) -> tuple[float, float, float]:
    """(precision, recall, share of proposals warned) of one warning variant."""
    warned = np.concatenate([o.warned[name] for o in outcomes])
    wrong = np.concatenate([o.wrong for o in outcomes]).astype(bool)
    precision = float(wrong[warned].mean()) if warned.any() else float("nan")
    recall = float(warned[wrong].mean()) if wrong.any() else float("nan")
    return precision, recall, float(warned.mean())


def _windows_section(r: Results) -> list[str]:
    lines = [
        "### Windows: fixed 3 s against confidence-scaled",
        "",
        f"{r.seeds} seeds × {r.steps} steps × 3 profiles, `sparc`, the person-like supervisor "
        "(`PersonSupervisor`, defaults). Each scaled mapping keeps `countdown_min_s` at its default and "
        "has `countdown_max_s` solved for the fixed policy's mean window (tuning below). *Too slow*: a "
        "proposal the child's rule calls wrong, which the person would have overridden, ran because the "
        "window ended first (per 1000 steps, mean ± sd over runs). *Deciding*: the person's time on "
        "proposals (its response time, or the whole window when that ran out), minutes per 1000 steps.",
        "",
    ]
    rows = []
    fixed = window_figures(r.outcomes["fixed 3 s"])
    for label, outcomes in r.outcomes.items():
        w, f = r.windows[label], window_figures(outcomes)
        settings = f"{FIXED_S:g} s" if label.startswith("fixed") else f"{w.low_s:g}–{w.high_s:g} s"
        rows.append(
            (
                label,
                settings,
                f"{f['mean_window']:.2f} s ({(f['mean_window'] / fixed['mean_window'] - 1) * 100:+.1f} %)",
                f"{f['slow_wrong']:.2f} ± {f['slow_wrong_sd']:.2f}",
                f"{f['busy_min']:.1f}",
                _ratio(f),
                pct(f["waited"]),
                pct(f["wrong_last_200"], 2),
            )
        )
    heads = (
        "policy",
        "windows",
        "mean window (vs fixed)",
        "wrong ran, too slow /1000",
        "deciding, min /1000",
        "window wrong / right",
        "waited",
        "wrong proposals, last 200",
    )
    lines += [table(heads, rows, "llrrrrrr"), ""]
    lin = window_figures(r.outcomes["scaled, linear"])
    ratio = lin["slow_wrong"] / fixed["slow_wrong"] if fixed["slow_wrong"] else float("nan")
    match = abs(lin["mean_window"] / fixed["mean_window"] - 1)
    goals = [
        ("same mean window (within 5 %)", f"{match * 100:.1f} %", verdict(match <= 0.05)),
        ("too slow: scaled ≤ ½ of fixed", f"{ratio:.2f} of fixed", verdict(ratio <= 0.5)),
        (
            "wrong proposals get ≥ 2× the time",
            f"{lin['window_wrong'] / lin['window_right']:.2f}×",
            verdict(lin["window_wrong"] >= 2 * lin["window_right"]),
        ),
    ]
    lines += [
        "Goals (`scaled, linear`, the policy's mapping):",
        "",
        table(("goal", "measured", ""), goals, "lrl"),
    ]
    lines += ["", "Per profile, fixed against scaled (linear):", ""]
    rows = []
    for p in PROFILES:
        for label in ("fixed 3 s", "scaled, linear"):
            f = window_figures([o for o in r.outcomes[label] if o.task.profile == p])
            rows.append(
                (
                    p,
                    label,
                    f"{f['mean_window']:.2f}",
                    f"{f['slow_wrong']:.2f}",
                    f"{f['busy_min']:.1f}",
                    f"{f['window_wrong'] / f['window_right']:.2f}×",
                )
            )
    heads = ("profile", "policy", "mean window s", "too slow /1000", "deciding min /1000", "wrong ÷ right")
    lines += [table(heads, rows, "llrrrr"), ""]
    trace = "; ".join(
        f"{label}: " + ", ".join(f"{high:g} s → {mean:.3f} s" for high, mean in tried)
        for label, tried in r.tuning.items()
    )
    lines += [f"Tuning (`countdown_max_s` tried → mean window): {trace}."]
    return lines


def _warnings_section(r: Results) -> list[str]:
    fixed = r.outcomes["fixed 3 s"]
    lines = [
        "### Warnings: precision and recall",
        "",
        "The fixed-3-s runs above, with every warning index of `WARNING_VARIANTS` kept beside the live "
        "one. *Precision*: share of warned proposals that the child's rule calls wrong; *recall*: share "
        "of wrong proposals that carried a warning; *warned*: share of all proposals. The last rows: the "
        f"`low` child after the same learner was supervised {r.steps} steps each on a `high` and an "
        "`asymmetric` child, their setbacks kept as the model's prior sessions.",
        "",
    ]
    rows = []
    for v in WARNING_VARIANTS:
        name = variant_name(v)
        cells: list[Any] = [name]
        for p in PROFILES:
            prec, rec, share = precision_recall([o for o in fixed if o.task.profile == p], name)
            cells.append(f"{pct(prec)} / {pct(rec)} ({pct(share)})")
        prec, rec, share = precision_recall(r.pretrained, name)
        cells.append(f"{pct(prec)} / {pct(rec)} ({pct(share)})")
        rows.append(cells)
    base = [_wrong_share([o for o in fixed if o.task.profile == p]) for p in PROFILES]
    rows.append(["*wrong proposals, all steps (the base rate)*", *base, _wrong_share(r.pretrained)])
    heads = (
        "space, radius",
        *(f"{p}: precision / recall (warned)" for p in PROFILES),
        "low after high + asym.",
    )
    lines.append(table(heads, rows, "lrrrr"))
    return lines


def _wrong_share(outcomes: Sequence[Outcome]) -> str:
    return pct(float(np.mean(np.concatenate([o.wrong for o in outcomes]))))


def _exclusion_section(r: Results) -> list[str]:
    lines = [
        "### Undoing what the learner learnt",
        "",
        "`ImperfectSupervisor(base, wrong_p=0.1, miss_p=0.1, seed=seed)` as in part 1 (a wrong choice "
        "one time in ten, a missed countdown one in ten). *Every wrong step excluded*: after each step "
        "whose executed action the child's rule would not have chosen (its wrong choices and the wrong "
        "proposals it let run), the supervisor excludes it (`Interaction.exclude`, the live layer's "
        "call), as one who notices would; *only its wrong choices*: the misses stay. `sparc`'s wrong "
        f"proposals (≠ the rule) in the last 200 of {r.steps} steps, mean over {r.seeds} seeds:",
        "",
    ]
    rows = []
    for _mode, label, _relearn in EXCLUSION_MODES:
        cells = [label]
        for p in PROFILES:
            flags = r.exclusions[label][p]
            cells.append(pct(float(np.mean([f[-min(200, f.size) :].mean() for f in flags])), 2))
        rows.append(cells)
    lines.append(table(("supervision", *PROFILES), rows, "lrrr"))
    return lines


def _guard_section(r: Results) -> list[str]:
    def steps(values: list[float]) -> str:
        arr = np.array(values, dtype=float)
        if np.isnan(arr).all():
            return "never"
        ok = arr[~np.isnan(arr)]
        never = int(np.isnan(arr).sum())
        text = f"median {np.median(ok):.0f} (min {ok.min():.0f}, max {ok.max():.0f})"
        return text + (f", never in {never}" if never else "")

    lines = [
        "### The attention guard",
        "",
        f"Defaults of `GuardSettings`. *Walks away*: the person-like supervisor (fixed 3 s) stops "
        f"answering at step {WALK_AWAY_AT}; the step after which the session paused itself (step "
        f"{WALK_AWAY_AT} is the first proposal nobody answered). *Rubber-stamper*: accepts every proposal "
        f"at {RUBBER_STAMP_MS:g} ms; the step at which the notice came. *Engaged*: the person-like "
        "supervisor throughout (the fixed-3-s runs above): how often the guard acted when it should not "
        "have; *asked*: share of proposals that waited for a choice when `ask_above_refusal` is "
        f"{ASK_ABOVE:g}.",
        "",
    ]
    rows = []
    asking = f"fixed 3 s, guard asks at {ASK_ABOVE:.0%} refusals"
    for p in PROFILES:
        walk = [o for o in r.walk_away if o.task.profile == p]
        stamp = [o for o in r.rubber_stamp if o.task.profile == p]
        engaged = [o for o in r.outcomes["fixed 3 s"] if o.task.profile == p]
        asked = [o for o in r.outcomes[asking] if o.task.profile == p]
        early = sum(o.guard["paused_at"] < WALK_AWAY_AT for o in walk)
        rows.append(
            (
                p,
                steps([o.guard["paused_at"] for o in walk]) + (f"; {early} paused before" if early else ""),
                steps([o.guard["notice_at"] for o in stamp]),
                fmt(float(np.mean([o.guard["pauses"] * 1000 / o.task.steps for o in engaged])), 2),
                fmt(float(np.mean([o.guard["notices"] * 1000 / o.task.steps for o in engaged])), 2),
                pct(float(np.mean([o.guard["asked"] for o in asked]))),
                pct(window_figures(asked)["wrong_last_200"], 2),
            )
        )
    heads = (
        "profile",
        "walks away: paused after step",
        "rubber-stamper: notice at step",
        "engaged: pauses /1000",
        "engaged: notices /1000",
        "asked",
        "wrong, last 200 (asking)",
    )
    lines.append(table(heads, rows, "lllrrrr"))
    return lines


def _person_section(r: Results) -> list[str]:
    rows = [
        (f"{margin:g}", f"{p50:.0f}", f"{p90:.0f}", pct(erred), pct(late))
        for margin, p50, p90, erred, late in r.person
    ]
    return [
        "### The person-like supervisor",
        "",
        "`PersonSupervisor` with its defaults, on a `high` child's state whose motivation lies *margin* "
        "above its 0.6 threshold (engagement far above: the rule says proposition), no deadline:",
        "",
        table(
            ("margin", "median ms", "90th percentile ms", "wrong answers", "slower than 3 s"), rows, "lrrrr"
        ),
    ]


def report(r: Results, ctx: Context) -> str:
    """The part (Markdown)."""
    del ctx  # no figures: the tables say it
    lines = [
        "Designs and sources: `docs/supervision.md`. Module: `bench/assist.py`.",
        "",
        *_windows_section(r),
        "",
        f"(`confirm below {CONFIRM_BELOW:g}`: the same tuned windows, and proposals under that confidence "
        "wait for the person, who then always answers.)",
        "",
        *_warnings_section(r),
        "",
        *_exclusion_section(r),
        "",
        *_guard_section(r),
        "",
        *_person_section(r),
    ]
    return "\n".join(lines)
