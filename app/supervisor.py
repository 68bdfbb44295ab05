"""Supervisors: who decides, for each proposal, which action runs.

Any callable ``(obs, proposed_action) -> action`` is a supervisor (see ``app.engine``); it may
also return ``None`` (no response before the countdown ran out, so the proposal runs) or an
:class:`~app.domain.Decision` carrying its response time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.domain import Action, Decision


def paper_rule(state: object, motivation_threshold: float, engagement_threshold: float) -> Action:
    """The paper's supervisor: motivation first, then engagement, then a proposition.

    ``state`` is (performance, engagement, motivation) as a sequence or array, or a mapping
    with those names (the API's proposal state).
    """
    if isinstance(state, dict):
        engagement, motivation = float(state["engagement"]), float(state["motivation"])
    else:
        _performance, engagement, motivation = (float(v) for v in np.asarray(state).reshape(-1)[:3])
    if motivation < motivation_threshold:
        return Action.ENCOURAGEMENT
    if engagement < engagement_threshold:
        return Action.WAVING
    return Action.PROPOSITION


@dataclass(slots=True)
class ScriptedSupervisor:
    """The paper's supervisor: motivation first, then engagement, then a proposition.

    Omniscient as in the paper: give it the child's own thresholds.
    """

    motivation_threshold: float = 0.6
    engagement_threshold: float = 0.6

    def __post_init__(self) -> None:
        for name in ("motivation_threshold", "engagement_threshold"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value!r}")

    def policy(self, obs: np.ndarray) -> int:
        """The action the rule wants for an observation (performance, engagement, motivation)."""
        return int(paper_rule(obs, self.motivation_threshold, self.engagement_threshold))

    def __call__(self, obs: np.ndarray, proposed_action: int) -> int:
        return self.policy(obs)


class FollowingSupervisor:
    """The paper's rule with the child's thresholds *now*: it follows a child whose thresholds
    change during the session (``ChildEnv(change=...)``), as a supervisor who sees the child
    progress would.

    ``source`` is anything with a ``profile`` holding ``motivation_threshold`` and
    ``engagement_threshold`` and a ``state`` (the env: the supervisor stays apart from
    ``app.sim``), read at every call. Called, it judges the child's true ``state``, not the
    observation it is shown: for a child seen through noise (``ChildEnv(observation_noise=...)``)
    the supervisor sees the child, the learner its noisy view; otherwise the two are equal.
    """

    __slots__ = ("source",)

    def __init__(self, source: object) -> None:
        self.source = source

    @property
    def motivation_threshold(self) -> float:
        return float(self.source.profile.motivation_threshold)  # type: ignore[attr-defined]

    @property
    def engagement_threshold(self) -> float:
        return float(self.source.profile.engagement_threshold)  # type: ignore[attr-defined]

    def policy(self, obs: np.ndarray) -> int:
        """The action the rule wants for an observation, with the current thresholds."""
        return int(paper_rule(obs, self.motivation_threshold, self.engagement_threshold))

    def __call__(self, obs: np.ndarray, proposed_action: int) -> int:
        return self.policy(self.source.state)  # type: ignore[attr-defined]


@dataclass(slots=True)
class ImperfectSupervisor:
    """A scripted supervisor with human failings, for robustness studies (paper, section 4).

    - with probability ``wrong_p`` it wants a wrong action (uniform among the other two);
    - with probability ``miss_p`` it misses the countdown: no response, the proposal runs;
    - its response time is log-normal (median ``rt_median_ms``, spread ``rt_sigma``); when a
      ``countdown_s`` is given, a response slower than the countdown is a miss too.
    """

    base: ScriptedSupervisor | FollowingSupervisor
    wrong_p: float = 0.0
    miss_p: float = 0.0
    rt_median_ms: float = 900.0
    rt_sigma: float = 0.5
    countdown_s: float | None = None
    seed: int | None = None
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("wrong_p", "miss_p"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
        if self.rt_median_ms <= 0 or self.rt_sigma < 0:
            raise ValueError("rt_median_ms must be positive and rt_sigma non-negative")
        if self.countdown_s is not None and self.countdown_s <= 0:
            raise ValueError(f"countdown_s must be positive or None, got {self.countdown_s!r}")
        self._rng = np.random.default_rng(self.seed)

    def __call__(self, obs: np.ndarray, proposed_action: int) -> Decision:
        rng = self._rng
        # Draw every random number every step, so the stream does not depend on the branch.
        wrong, miss, pick = rng.random(), rng.random(), rng.integers(2)
        rt = float(self.rt_median_ms * np.exp(self.rt_sigma * rng.standard_normal()))
        late = self.countdown_s is not None and rt > self.countdown_s * 1000.0
        if miss < self.miss_p or late:
            return Decision(None, None)
        action = self.base.policy(obs)
        if wrong < self.wrong_p:
            others = [a for a in range(len(Action)) if a != action]
            action = others[int(pick)]
        return Decision(action, rt)


@dataclass(frozen=True, slots=True)
class PersonResponse:
    """What a :class:`PersonSupervisor` did with one proposal (the benchmarks read it)."""

    response_time_ms: float
    """How long the person needed, whether or not the window was long enough."""
    wanted: int
    """The action the person would choose (the rule's, unless they erred)."""
    erred: bool
    """``wanted`` is not the rule's action (a misread near a threshold, or a slip)."""
    missed: bool
    """The window ran out first: no answer, the proposal ran."""


def _difficulty(
    state: np.ndarray, motivation_threshold: float, engagement_threshold: float
) -> tuple[float, int]:
    """The margin of the rule's closest comparison to its threshold, and which one (0 m, 1 e)."""
    _p, e, m = (float(v) for v in state)
    if m < motivation_threshold:
        return motivation_threshold - m, 0
    dm, de = m - motivation_threshold, abs(e - engagement_threshold)
    return (dm, 0) if dm <= de else (de, 1)


@dataclass(slots=True)
class PersonSupervisor:
    """The paper's rule at a person's pace and with a person's errors, for simulation.

    Per proposal it draws a response time ``t0 + D + A`` (ms): ``t0`` the non-decision time
    (seeing the proposal, pressing the key); ``D`` the first passage of a drift-diffusion process
    (Ratcliff and McKoon's model of two-choice decisions) started between two bounds ``boundary``
    apart, with noise 0.1 and a drift of ``drift_per_unit`` times the state's margin to the
    threshold that decides the rule, so it is slow and unsure near a threshold; ``A`` exponential
    with mean ``attention_ms`` (turning from the child to the screen). Reaching the lower bound
    misreads that comparison; with probability ``error_p`` it slips to a random other action.
    If the response comes after ``window_s`` (set per proposal by whoever shows it; ``None``: no
    deadline), it is a miss: no answer, the proposal runs. It accepts actively when it agrees.
    ``docs/supervision.md`` grounds the defaults in published choice-reaction-time fits.
    """

    base: ScriptedSupervisor | FollowingSupervisor
    window_s: float | None = 3.0
    t0_ms: float = 400.0
    boundary: float = 0.2
    drift_per_unit: float = 16.0
    attention_ms: float = 600.0
    error_p: float = 0.0
    step_ms: float = 5.0
    seed: int | None = None
    last: PersonResponse | None = field(default=None, init=False)
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("t0_ms", "attention_ms"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be a non-negative number of ms, got {getattr(self, name)!r}")
        for name in ("boundary", "drift_per_unit", "step_ms"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not 0.0 <= self.error_p <= 1.0:
            raise ValueError(f"error_p must be a probability in [0, 1], got {self.error_p!r}")
        if self.window_s is not None and not self.window_s > 0:
            raise ValueError(f"window_s must be positive or None, got {self.window_s!r}")
        self._rng = np.random.default_rng(self.seed)

    def _decision_time_ms(self, drift: float) -> tuple[float, bool]:
        """A first passage of the diffusion (Euler steps of ``step_ms``); whether it hit the lower bound."""
        dt, noise, a = self.step_ms / 1000.0, 0.1, self.boundary
        x, steps = a / 2.0, 0
        while True:
            path = x + np.cumsum(drift * dt + noise * np.sqrt(dt) * self._rng.standard_normal(256))
            out = np.flatnonzero((path >= a) | (path <= 0.0))
            if out.size:
                i = int(out[0])
                return (steps + i + 1) * self.step_ms, bool(path[i] <= 0.0)
            x, steps = float(path[-1]), steps + 256

    def respond(self, obs: np.ndarray) -> PersonResponse:
        """Judge one observation: the response time and the action wanted (``last`` keeps it)."""
        state = np.asarray(obs, dtype=np.float64).reshape(-1)[:3]
        b = self.base
        margin, which = _difficulty(state, b.motivation_threshold, b.engagement_threshold)
        decision_ms, misread = self._decision_time_ms(self.drift_per_unit * margin)
        rt = self.t0_ms + decision_ms + float(self._rng.exponential(self.attention_ms))
        slip, pick = self._rng.random() < self.error_p, int(self._rng.integers(2))
        seen = state.copy()
        if misread:  # the closest comparison read on the wrong side of its threshold
            threshold = b.motivation_threshold if which == 0 else b.engagement_threshold
            index = 2 if which == 0 else 1
            seen[index] = threshold - 1e-6 if state[index] >= threshold else threshold
        wanted = b.policy(seen)
        if slip:
            wanted = [a for a in range(len(Action)) if a != wanted][pick]
        missed = self.window_s is not None and rt > self.window_s * 1000.0
        self.last = PersonResponse(rt, wanted, wanted != b.policy(state), missed)
        return self.last

    def __call__(self, obs: np.ndarray, proposed_action: int) -> Decision:
        r = self.respond(obs)
        return Decision(None, None) if r.missed else Decision(r.wanted, r.response_time_ms)
