"""Learners from a maintained library (scikit-learn), trained online on the same decisions.

For the comparison in ``docs/results.md``: ``knn`` (k nearest neighbours, as in the method's
later work), ``logreg`` (multinomial logistic regression) and ``gp`` (a Gaussian-process
classifier). Each keeps every decision, as sparc does, and refits its model on them: after each
of the first ``warmup`` decisions, then every ``refit_every`` decisions, and at once after a
surprise (the executed action is not the one it proposed). The replay is sparc's where the model
allows it: ``logreg`` weights the last ``recent_window`` decisions so that they carry
``recent_share`` of the total weight (sparc draws that share of each minibatch from them);
``knn`` looks at all of them; ``gp`` (cubic in the decisions) at the last ``gp_window`` only.
Inputs are standardised by the mean and deviation of the decisions fitted on.

When to refit is a function of the decision log only, and each fit is deterministic, so
:meth:`LibraryLearner.load_state_dict` refits on the decisions of the last fit and continues
bit for bit. scikit-learn is one of SPARC Studio's dependencies (``make install`` installs it);
where it is missing all the same, ``make_learner`` says how to install it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from app.domain import N_ACTIONS, Proposal

KINDS: tuple[str, ...] = ("knn", "logreg", "gp")


@dataclass(frozen=True, slots=True)
class LibraryConfig:
    """The library learners' knobs (each uses the ones of its model)."""

    refit_every: int = 5
    """A regular refit every this many decisions (surprises refit at once)."""
    warmup: int = 30
    """Refit after every one of the first decisions."""
    recent_window: int = 200
    recent_share: float = 0.5
    """``logreg``: the last ``recent_window`` decisions carry this share of the weight."""
    neighbours: int = 5
    """``knn``: how many neighbours vote (weighted by the inverse of their distance)."""
    C: float = 100.0
    """``logreg``: inverse regularisation strength."""
    length_scale: float = 0.5
    """``gp``: the RBF kernel's length scale, in standardised inputs (kept fixed: no optimiser)."""
    gp_window: int = 100
    """``gp``: it fits on the last this many decisions."""

    def __post_init__(self) -> None:
        for name in ("refit_every", "warmup", "recent_window", "neighbours", "gp_window"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        for name in ("C", "length_scale"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        share = self.recent_share
        if isinstance(share, bool) or not isinstance(share, int | float) or not 0 <= share < 1:
            raise ValueError(f"recent_share must be a number in [0, 1), got {share!r}")


def _require_sklearn() -> None:
    try:
        import sklearn  # noqa: F401
    except ImportError:
        raise ImportError(
            "the knn, logreg and gp learners need scikit-learn: reinstall SPARC Studio (make install)"
        ) from None


class LibraryLearner:
    """A scikit-learn classifier refitted on every kept decision (see the module's docstring)."""

    def __init__(self, kind: str, config: LibraryConfig | None = None, *, seed: int | None = None) -> None:
        if kind not in KINDS:
            raise ValueError(f"unknown library learner {kind!r}: expected one of {', '.join(KINDS)}")
        _require_sklearn()
        self.name = kind
        self.config = config or LibraryConfig()
        self.seed = seed
        self._reset()

    def _reset(self) -> None:
        self._obs = np.zeros((256, 3), dtype=np.float32)
        self._actions = np.zeros(256, dtype=np.int64)
        self.decisions = 0
        self.fitted = 0
        """How many of the first decisions the model was last fitted on."""
        self._model: Any = None
        self._classes: list[int] = []
        self._mean = np.zeros(3)
        self._scale = np.ones(3)

    # -- propose -----------------------------------------------------------------------------

    def _probabilities(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64).reshape(-1)
        if x.shape != (3,):
            raise ValueError(f"expected an observation of 3 values, got shape {np.shape(obs)}")
        probs = np.zeros(N_ACTIONS)
        if self._model is None:
            if self._classes:  # one action seen so far: that one
                probs[self._classes[0]] = 1.0
            else:
                probs[:] = 1.0 / N_ACTIONS
            return probs
        p = self._model.predict_proba(((x - self._mean) / self._scale).reshape(1, -1))[0]
        probs[self._classes] = p
        return probs

    def propose(self, obs: np.ndarray) -> Proposal:
        """The most probable action; scores ``2p - 1``; confidence the margin of the two best."""
        probs = self._probabilities(obs)
        action = int(np.argmax(probs))
        ranked = np.sort(probs)[::-1]
        confidence = float(min(1.0, max(0.0, ranked[0] - ranked[1])))
        return Proposal(action, tuple(float(2.0 * q - 1.0) for q in probs), confidence)

    # -- learn -------------------------------------------------------------------------------

    def learn(self, obs: np.ndarray, executed_action: int) -> None:
        """Keep the decision; refit on the schedule, or at once after a surprise."""
        action = int(executed_action)
        if not 0 <= action < N_ACTIONS:
            raise ValueError(f"executed_action must be 0..{N_ACTIONS - 1}, got {executed_action!r}")
        surprised = int(np.argmax(self._probabilities(obs))) != action
        n = self.decisions
        if n == len(self._actions):
            self._obs = np.concatenate([self._obs, np.zeros_like(self._obs)])
            self._actions = np.concatenate([self._actions, np.zeros_like(self._actions)])
        self._obs[n] = np.asarray(obs, dtype=np.float32).reshape(-1)
        self._actions[n] = action
        self.decisions = n + 1
        c = self.config
        if surprised or self.decisions <= c.warmup or self.decisions % c.refit_every == 0:
            self._fit(self.decisions)

    def _fit(self, n: int) -> None:
        """Fit the model on the first ``n`` decisions (deterministic)."""
        c = self.config
        low = max(0, n - c.gp_window) if self.name == "gp" else 0
        x = self._obs[low:n].astype(np.float64)
        y = self._actions[low:n]
        self.fitted = n
        self._classes = sorted({int(a) for a in y})
        self._mean = x.mean(axis=0)
        self._scale = np.maximum(x.std(axis=0), 0.02)
        if len(self._classes) < 2:
            self._model = None
            return
        z = (x - self._mean) / self._scale
        self._model = self._estimator(len(y))
        if self.name == "logreg":
            self._model.fit(z, y, sample_weight=self._weights(len(y)))
        else:
            self._model.fit(z, y)

    def _weights(self, n: int) -> np.ndarray:
        c = self.config
        w = np.ones(n)
        recent = min(n, c.recent_window)
        if n > recent and c.recent_share > 0:
            old = n - recent
            # recent * r_w / (recent * r_w + old) = share
            w[old:] = c.recent_share * old / ((1.0 - c.recent_share) * recent)
        return w

    def _estimator(self, n: int) -> Any:
        c = self.config
        if self.name == "knn":
            from sklearn.neighbors import KNeighborsClassifier

            return KNeighborsClassifier(n_neighbors=min(c.neighbours, n), weights="distance")
        if self.name == "logreg":
            from sklearn.linear_model import LogisticRegression

            return LogisticRegression(C=c.C, max_iter=500)
        from sklearn.gaussian_process import GaussianProcessClassifier
        from sklearn.gaussian_process.kernels import RBF

        return GaussianProcessClassifier(kernel=RBF(c.length_scale), optimizer=None)

    # -- save and restore --------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Every decision and how many of them the model was last fitted on."""
        n = self.decisions
        return {
            "name": self.name,
            "config": asdict(self.config),
            "seed": self.seed,
            "obs": self._obs[:n].tolist(),
            "actions": self._actions[:n].tolist(),
            "fitted": self.fitted,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned: the decisions, then the same fit again."""
        if state.get("name") != self.name:
            raise ValueError(f"not a {self.name} learner's state: {state.get('name')!r}")
        self.config = LibraryConfig(**state["config"])
        self.seed = state["seed"]
        self._reset()
        obs = np.asarray(state["obs"], dtype=np.float32).reshape(-1, 3)
        actions = np.asarray(state["actions"], dtype=np.int64)
        n = len(actions)
        size = max(256, 1 << max(0, n - 1).bit_length())
        self._obs = np.zeros((size, 3), dtype=np.float32)
        self._actions = np.zeros(size, dtype=np.int64)
        self._obs[:n], self._actions[:n] = obs, actions
        self.decisions = n
        if state["fitted"]:
            self._fit(int(state["fitted"]))
