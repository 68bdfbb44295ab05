"""The simulated child: a Gymnasium environment after the paper's minimal child model.

The paper's figure 2 (the model) is missing from its text; ``docs/child-model.md`` gives the
equations below, the constants and why they were chosen. In short, every step:

1. engagement and motivation fall, whatever the robot does (``decay``);
2. the robot's action acts on the child, judged on the state *before* the step:
   encouragement raises motivation, waving raises engagement, and a proposition is a good
   classification (performance rises) when motivation and engagement are both at or above the
   child's thresholds, a bad one (performance falls) otherwise;
3. values are clipped to [0, 1] and rounded to float32, so the observation *is* the state
   (unless the child is seen through noise: ``observation_noise``).

Every amplitude is drawn from a normal distribution with the env's own ``np_random``. Two settings
make a child harder to follow (``docs/child-model.md``): thresholds that drift slowly over the
session (:class:`ThresholdDrift`), and observations seen through Gaussian noise while the rule
judges the true state.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from app.domain import PAPER_CHILDREN, Action


@dataclass(frozen=True, slots=True)
class ChildProfile:
    """The thresholds a proposition needs to be a good classification."""

    motivation_threshold: float
    engagement_threshold: float
    name: str = "custom"

    def __post_init__(self) -> None:
        for field in ("motivation_threshold", "engagement_threshold"):
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
                raise ValueError(f"{field} must be a number in [0, 1], got {value!r}")


PROFILES: dict[str, ChildProfile] = {
    name.value: ChildProfile(motivation, engagement, name.value)
    for name, (motivation, engagement) in PAPER_CHILDREN.items()
}
"""The paper's three children: highly, asymmetrically and lowly responsive."""


def get_profile(name: str) -> ChildProfile:
    """A named profile; ``ValueError`` lists the known ones."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown child profile {name!r}: expected one of {', '.join(PROFILES)}") from None


@dataclass(frozen=True, slots=True)
class ChildDynamics:
    """The constants of the child model (mean, standard deviation of each amplitude)."""

    decay_mean: float = 0.05
    """Per-step fall of engagement and of motivation (each drawn separately)."""
    decay_std: float = 0.015
    boost_mean: float = 0.12
    """Rise of motivation after encouragement, of engagement after waving."""
    boost_std: float = 0.04
    learn_mean: float = 0.01
    """Fraction of the remaining way to 1 (good) or to 0 (bad) that performance moves per proposition."""
    learn_std: float = 0.004
    initial_performance: float = 0.3
    initial_low: float = 0.3
    """Engagement and motivation start uniform in [initial_low, initial_high]."""
    initial_high: float = 0.9
    coupling: float = 0.0
    """Extra fall of motivation per step, times how far engagement is below 1: a child who is
    not paying attention loses heart too (0: the two fall independently)."""


DYNAMICS: dict[str, ChildDynamics] = {
    "default": ChildDynamics(),
    "volatile": ChildDynamics(decay_mean=0.08, decay_std=0.03, boost_mean=0.2, boost_std=0.08),
    "coupled": ChildDynamics(coupling=0.04, boost_mean=0.15),
}
"""Children with other dynamics than the default (``docs/child-model.md``, "Other dynamics")."""


def get_dynamics(name: str) -> ChildDynamics:
    """Named dynamics; ``ValueError`` lists the known ones."""
    try:
        return DYNAMICS[name]
    except KeyError:
        raise ValueError(f"unknown child dynamics {name!r}: expected one of {', '.join(DYNAMICS)}") from None


@dataclass(frozen=True, slots=True)
class ProfileChange:
    """The child's thresholds change: from step ``at`` on (0-based), the child is ``to``."""

    at: int
    to: ChildProfile

    def __post_init__(self) -> None:
        if isinstance(self.at, bool) or not isinstance(self.at, int) or self.at < 0:
            raise ValueError(f"a profile change's step must be a non-negative integer, got {self.at!r}")
        if not isinstance(self.to, ChildProfile):
            raise ValueError(f"a profile change needs a ChildProfile to change to, got {self.to!r}")


@dataclass(frozen=True, slots=True)
class ThresholdDrift:
    """The child's thresholds drift linearly by ``by`` over the first ``steps`` steps, then stay.

    Each threshold ends at its value plus ``by``, or at 0.95 (0.05 for a negative ``by``) where
    that would leave [0, 1]: the paper's ``low`` child (0.9) drifts to 0.95. After a change of
    profile the drift carries on from the new profile's thresholds.
    """

    by: float
    steps: int

    def __post_init__(self) -> None:
        by = self.by
        if isinstance(by, bool) or not isinstance(by, int | float) or not -1.0 <= by <= 1.0 or by == 0:
            raise ValueError(f"a drift of the thresholds must be a non-zero number in [-1, 1], got {by!r}")
        steps = self.steps
        if isinstance(steps, bool) or not isinstance(steps, int) or steps <= 0:
            raise ValueError(f"a drift's number of steps must be a positive integer, got {steps!r}")

    def target(self, threshold: float) -> float:
        """Where one threshold ends."""
        end = threshold + self.by
        return end if 0.0 <= end <= 1.0 else (0.95 if self.by > 0 else 0.05)

    def at(self, profile: ChildProfile, step: int) -> ChildProfile:
        """The profile's thresholds after ``step`` steps of drift."""
        f = min(step, self.steps) / self.steps
        m, e = profile.motivation_threshold, profile.engagement_threshold
        return ChildProfile(m + f * (self.target(m) - m), e + f * (self.target(e) - e), profile.name)


def _stream_key(rng: np.random.Generator) -> list[int]:
    """A seed for another stream from ``rng``'s state (read, not advanced)."""
    state = rng.bit_generator.state
    inner = state.get("state")
    if isinstance(inner, dict) and "state" in inner:  # PCG64 (gymnasium's) and its kin
        value = int(inner["state"])
    else:  # pragma: no cover - another bit generator: its whole state, as text, hashed stably
        value = int.from_bytes(hashlib.sha256(repr(state).encode()).digest()[:16], "little")
    return [value & (2**64 - 1), value >> 64, 0x6E6F6973]  # the last word: "nois"


def _f32(x: float) -> float:
    return float(np.float32(x))


class ChildEnv(gym.Env[np.ndarray, np.int64]):
    """A simulated child playing a categorisation game with the robot.

    Observation ``Box(0, 1, (3,), float32)`` = (performance, engagement, motivation);
    actions ``Discrete(3)`` = 0 encouragement, 1 waving, 2 proposition; reward = change in
    performance. The episode never terminates; ``max_steps`` truncates it if given.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium's convention

    def __init__(
        self,
        profile: str | ChildProfile = "high",
        *,
        dynamics: ChildDynamics | None = None,
        max_steps: int | None = None,
        change: ProfileChange | None = None,
        drift: ThresholdDrift | None = None,
        observation_noise: float = 0.0,
    ) -> None:
        self.initial_profile = get_profile(profile) if isinstance(profile, str) else profile
        self.profile = self.initial_profile
        self.change = change
        """Thresholds that change during the session (``None``: they never do). ``profile`` is
        the child's profile now: a supervisor following the child reads it before each step."""
        self.drift = drift
        """Thresholds that drift during the session (``None``: they do not)."""
        noise = observation_noise
        if isinstance(noise, bool) or not isinstance(noise, int | float) or not 0.0 <= noise <= 0.5:
            raise ValueError(f"observation_noise must be a standard deviation in [0, 0.5], got {noise!r}")
        self.observation_noise = float(noise)
        """The observation is the state plus N(0, this) per value, clipped to [0, 1] (0: the state)."""
        self._noise_rng = np.random.default_rng(0)
        self.dynamics = dynamics or ChildDynamics()
        if max_steps is not None and max_steps <= 0:
            raise ValueError(f"max_steps must be positive, got {max_steps}")
        self.max_steps = max_steps
        self.observation_space = spaces.Box(0.0, 1.0, shape=(3,), dtype=np.float32)
        self.action_space = spaces.Discrete(3)
        self._state = np.zeros(3, dtype=np.float64)
        self._steps = 0

    # -- gymnasium API ---------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start a new game; ``options={"state": (p, e, m)}`` sets the initial state."""
        super().reset(seed=seed)
        d = self.dynamics
        if options and "state" in options:
            state = np.asarray(options["state"], dtype=np.float64)
            if state.shape != (3,) or not np.all((state >= 0) & (state <= 1)):
                raise ValueError("options['state'] must be 3 values in [0, 1]")
        else:
            e, m = self.np_random.uniform(d.initial_low, d.initial_high, size=2)
            state = np.array([d.initial_performance, e, m])
        self._state = self._round(state)
        self._steps = 0
        if self.observation_noise:
            # A stream of its own, seeded from the dynamics' state without drawing from it, so the
            # child's trajectory is the one it has without noise, step for step.
            self._noise_rng = np.random.default_rng(_stream_key(self.np_random))
        self._apply_change()
        return self._obs(), self._info(good=None)

    def step(self, action):
        """Apply one robot action; returns ``(obs, reward, terminated, truncated, info)``."""
        act = Action(int(action))
        d, rng = self.dynamics, self.np_random
        p, e, m = (float(v) for v in self._state)
        good: bool | None = None

        if act is Action.PROPOSITION:
            good = m >= self.profile.motivation_threshold and e >= self.profile.engagement_threshold
            rate = max(0.0, rng.normal(d.learn_mean, d.learn_std))
            p = p + rate * (1.0 - p) if good else p - rate * p
        elif act is Action.ENCOURAGEMENT:
            m += rng.normal(d.boost_mean, d.boost_std)
        else:
            e += rng.normal(d.boost_mean, d.boost_std)

        # Time passes whatever the robot does; the fall is never negative (monotonic).
        e -= max(0.0, rng.normal(d.decay_mean, d.decay_std))
        m -= max(0.0, rng.normal(d.decay_mean, d.decay_std))
        if d.coupling:  # no draw: the default dynamics keep their random stream
            m -= d.coupling * (1.0 - float(self._state[1]))

        before = float(self._state[0])
        self._state = self._round(np.array([p, e, m]))
        self._steps += 1
        self._apply_change()
        truncated = self.max_steps is not None and self._steps >= self.max_steps
        return self._obs(), float(self._state[0]) - before, False, truncated, self._info(good=good)

    # -- save and restore --------------------------------------------------------------------

    def get_state(self) -> dict[str, Any]:
        """The env's whole state (values, step count, RNG), JSON-serialisable."""
        return {
            "state": [float(v) for v in self._state],
            "steps": self._steps,
            "rng": self.np_random.bit_generator.state,
            "profile": asdict(self.profile),
            "dynamics": asdict(self.dynamics),
            "initial_profile": asdict(self.initial_profile),
            "change": None if self.change is None else {"at": self.change.at, "to": asdict(self.change.to)},
            "drift": None if self.drift is None else asdict(self.drift),
            "observation_noise": self.observation_noise,
            "noise_rng": self._noise_rng.bit_generator.state,
        }

    def set_state(self, saved: dict[str, Any]) -> None:
        """Restore what :meth:`get_state` returned; the next steps are bit-identical."""
        self.profile = ChildProfile(**saved["profile"])
        self.initial_profile = ChildProfile(**saved.get("initial_profile", saved["profile"]))
        change = saved.get("change")
        self.change = (
            None if change is None else ProfileChange(int(change["at"]), ChildProfile(**change["to"]))
        )
        drift = saved.get("drift")  # absent from states saved before drifting children
        self.drift = None if drift is None else ThresholdDrift(float(drift["by"]), int(drift["steps"]))
        self.observation_noise = float(saved.get("observation_noise", 0.0))
        if "noise_rng" in saved:
            self._noise_rng.bit_generator.state = saved["noise_rng"]
        self.dynamics = replace(ChildDynamics(), **saved["dynamics"])
        self._state = np.asarray(saved["state"], dtype=np.float64)
        self._steps = int(saved["steps"])
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = saved["rng"]
        self._np_random = rng

    # -- helpers -----------------------------------------------------------------------------

    @property
    def state(self) -> np.ndarray:
        """The child's true state (performance, engagement, motivation), whatever the noise shows."""
        return self._state.astype(np.float32)

    def _apply_change(self) -> None:
        """The profile of the step about to be judged: before ``change.at`` the initial one, then
        drifted by ``drift`` if it drifts."""
        c = self.change
        base = c.to if c is not None and self._steps >= c.at else self.initial_profile
        self.profile = base if self.drift is None else self.drift.at(base, self._steps)

    @staticmethod
    def _round(state: np.ndarray) -> np.ndarray:
        # Rounding the state to float32 makes the observation exactly the state, so an
        # omniscient supervisor reading the observation sees what the child's rule sees.
        return np.clip(state, 0.0, 1.0).astype(np.float32).astype(np.float64)

    def _obs(self) -> np.ndarray:
        if not self.observation_noise:
            return self._state.astype(np.float32)
        seen = self._state + self._noise_rng.normal(0.0, self.observation_noise, size=3)
        return np.clip(seen, 0.0, 1.0).astype(np.float32)

    def _info(self, *, good: bool | None) -> dict[str, Any]:
        return {"good_proposition": good, "profile": self.profile.name}
