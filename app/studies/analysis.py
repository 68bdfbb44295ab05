"""A study's results: one row per participant x condition, the summary, the paired comparison, power.

The comparison is within subjects (every participant meets every condition), so each measure is
compared with a **paired t-test** and, because a handful of participants rarely justifies
normality, the **Wilcoxon signed-rank test** beside it; the effect size is Cohen's d_z (the mean
of the paired differences over their standard deviation) with a 95 % confidence interval of the
mean difference. Both tests are SciPy's (``scipy.stats.ttest_rel``, ``scipy.stats.wilcoxon``):
SciPy is maintained, already pulled by the scientific stack, and its implementations are the
reference ones (pingouin wraps the same tests with more dependencies).

Power is found by simulation (``docs/studies.md``): participants' paired differences are drawn
with replacement from a simulated study's, the paired t-test is run on ``n`` of them, and the
power at ``n`` is the share of draws with p < alpha; the answer is the smallest ``n`` whose power
reaches the target.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from app.domain import TLX_MAX, TLX_MIN, TLX_SCALES

#: The measures the summary and the comparison report, with how to say them.
MEASURES: dict[str, str] = {
    "intervention_ratio": "intervention ratio (interventions / steps)",
    "agreement": "agreement with the expert rule",
    "final_performance": "child's final performance",
    "median_response_ms": "median response time (ms)",
    "time_to_finish_s": "time to finish (s)",
    "tlx": f"raw NASA-TLX ({TLX_MIN}-{TLX_MAX})",
}


def raw_tlx(answers: dict[str, float]) -> float:
    """The raw (unweighted) NASA-TLX score: the mean of the six subscales."""
    return float(np.mean([answers[s] for s in TLX_SCALES]))


@dataclass(frozen=True, slots=True)
class ResultRow:
    """One participant in one condition."""

    participant: str
    condition: str
    position: int
    """1 for the participant's first condition, 2 for the second, …"""
    steps: int
    interventions: int
    intervention_ratio: float
    agreement: float
    final_performance: float
    median_response_ms: float | None
    time_to_finish_s: float | None
    tlx: float | None = None
    """Raw NASA-TLX (``None`` until the questionnaire is answered)."""
    tlx_scales: dict[str, float] = field(default_factory=dict)
    session_id: str | None = None
    """The session the row is made from (``None``: a simulated participant's)."""
    tlx_set_at: dict[str, str] | None = None
    """When the participant set each TLX scale (ISO times; ``None``: not answered, or not known)."""
    steps_left_out: int = 0
    """Steps of the session not counted in this row: nobody decided them (their countdown ran out
    while no page of the session was open and visible; ``app/sessions/attended.py``)."""

    def as_dict(self) -> dict[str, Any]:
        """The row as plain values, the TLX subscales as ``tlx_<scale>`` columns."""
        out = asdict(self)
        scales = out.pop("tlx_scales")
        for s in TLX_SCALES:
            out[f"tlx_{s}"] = scales.get(s)
        return out


@dataclass(frozen=True, slots=True)
class Comparison:
    """One measure between two conditions, within subjects."""

    measure: str
    a: str
    b: str
    n: int
    mean_a: float
    mean_b: float
    mean_difference: float
    """Mean of (a - b) over the participants who have both."""
    ci95: tuple[float, float]
    t: float
    p_t: float
    p_wilcoxon: float
    d_z: float


def values(rows: Iterable[ResultRow], measure: str) -> dict[tuple[str, str], float]:
    """``(participant, condition) -> value`` of a measure (rows without it are left out)."""
    out = {}
    for r in rows:
        value = getattr(r, measure)
        if value is not None and math.isfinite(value):
            out[(r.participant, r.condition)] = float(value)
    return out


def summary(rows: Sequence[ResultRow], conditions: Sequence[str]) -> dict[str, dict[str, dict[str, float]]]:
    """Per condition, per measure: mean, sd (n - 1) and n."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for c in conditions:
        out[c] = {}
        for m in MEASURES:
            got = [v for (_p, cond), v in values(rows, m).items() if cond == c]
            sd = float(np.std(got, ddof=1)) if len(got) > 1 else float("nan")
            out[c][m] = {"mean": float(np.mean(got)) if got else float("nan"), "sd": sd, "n": len(got)}
    return out


def paired(rows: Sequence[ResultRow], measure: str, a: str, b: str) -> tuple[np.ndarray, np.ndarray]:
    """The values of ``a`` and ``b`` of the participants who have both, in participant order."""
    got = values(rows, measure)
    people = sorted({p for (p, c) in got if c == a} & {p for (p, c) in got if c == b})
    return np.array([got[(p, a)] for p in people]), np.array([got[(p, b)] for p in people])


def compare(rows: Sequence[ResultRow], measure: str, a: str, b: str) -> Comparison:
    """The paired comparison of ``measure`` between conditions ``a`` and ``b``."""
    from scipy import stats

    xa, xb = paired(rows, measure, a, b)
    diff = xa - xb
    n = len(diff)
    nan = float("nan")
    if n < 2:
        return Comparison(measure, a, b, n, _mean(xa), _mean(xb), _mean(diff), (nan, nan), nan, nan, nan, nan)
    sd = float(np.std(diff, ddof=1))
    mean = float(diff.mean())
    half = float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n) if sd > 0 else 0.0
    if sd > 0:
        test = stats.ttest_rel(xa, xb)
        t, p_t = float(test.statistic), float(test.pvalue)
        p_w = float(stats.wilcoxon(xa, xb, zero_method="zsplit").pvalue)
    else:  # identical differences: no spread to test against
        t, p_t, p_w = (
            (math.copysign(math.inf, mean) if mean else nan),
            (0.0 if mean else 1.0),
            (0.0 if mean else 1.0),
        )
    d_z = mean / sd if sd > 0 else (math.copysign(math.inf, mean) if mean else 0.0)
    return Comparison(
        measure,
        a,
        b,
        n,
        float(xa.mean()),
        float(xb.mean()),
        mean,
        (mean - half, mean + half),
        t,
        p_t,
        p_w,
        d_z,
    )


def _mean(x: np.ndarray) -> float:
    return float(x.mean()) if len(x) else float("nan")


def power(
    differences: Sequence[float],
    *,
    alpha: float = 0.05,
    target: float = 0.8,
    max_n: int = 200,
    draws: int = 2000,
    seed: int = 0,
) -> tuple[int | None, dict[int, float]]:
    """Participants needed for ``target`` power: ``(n or None if beyond max_n, {n: power})``.

    ``differences`` are simulated participants' paired differences (condition a - b); samples of
    ``n`` are drawn with replacement and tested with a two-sided paired (one-sample) t-test.
    """
    from scipy import stats

    diff = np.asarray(differences, dtype=float)
    if len(diff) < 2:
        raise ValueError("power needs the paired differences of at least two simulated participants")
    rng = np.random.default_rng(seed)
    curve: dict[int, float] = {}
    for n in range(2, max_n + 1):
        sample = rng.choice(diff, size=(draws, n), replace=True)
        sd = sample.std(axis=1, ddof=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = sample.mean(axis=1) / (sd / math.sqrt(n))
        p = 2 * stats.t.sf(np.abs(np.nan_to_num(t, nan=0.0, posinf=1e9, neginf=-1e9)), n - 1)
        curve[n] = float(np.mean(p < alpha))
        if curve[n] >= target:
            return n, curve
    return None, curve
