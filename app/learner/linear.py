"""A linear path beside the sparc learner's networks: an online multinomial logistic model.

A supervisor's rule of thresholds is, to a first approximation, linear in the inputs: a logistic
model fitted to convergence on a few dozen decisions draws its three regions nearly right, where
the networks, a few Adam steps per decision, are still far from it. So while the learner is new
to a child (the first ``SparcConfig.linear_decisions`` of its decisions, counted from the start or
:meth:`~app.learner.sparc.SparcLearner.as_prior`; ``change_linear_decisions`` from a detected
change; the tree of ``tree.py`` proposes ahead of both while it leads) both propose, and where
they disagree the proposal is the more confident one's (the margin between its two best
probabilities). The networks learn exactly as without it: their surprises are their own.

The model: ``softmax(W x + b)`` on the raw inputs, centred at 0.5 and scaled by ``SCALE``,
fitted by Newton's method (with a backtracking line search) on the ridge-penalised
cross-entropy of the child's decisions, warm-started from the last fit: ``linear_iterations`` Newton
steps after each decision it got wrong, and every ``linear_refit_every`` decisions. numpy, float64,
no randomness: the same decisions give the same model, so a restored learner continues bit for bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from app.domain import N_ACTIONS

N_FEATURES = 4  # three inputs and a constant
_DIAGONAL = np.arange(N_ACTIONS)
SCALE = 10.0
"""Inputs enter as ``(x - 0.5) * SCALE``: the boundaries the rule draws need weights of a few
tens, which Newton's method reaches in a few steps from zero."""


class LinearPath:
    """The logistic model of the decisions since ``start`` (the first decision of this child)."""

    def __init__(self, ridge: float = 1e-4, *, iterations: int = 3) -> None:
        self.ridge, self.iterations = ridge, iterations
        self.theta = np.zeros((N_FEATURES, N_ACTIONS))
        self.start = 0

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        """The three probabilities at one input."""
        # Nine products in plain floats: a few numpy calls on a (1, 4) row cost ten times more.
        a, b, c = np.asarray(x, dtype=np.float64).reshape(-1).tolist()
        a, b, c = (a - 0.5) * SCALE, (b - 0.5) * SCALE, (c - 0.5) * SCALE
        w0, w1, w2, bias = self.theta.tolist()
        z = [a * w0[k] + b * w1[k] + c * w2[k] + bias[k] for k in range(N_ACTIONS)]
        top = max(z)
        e = [math.exp(v - top) for v in z]
        total = sum(e)
        return np.array([v / total for v in e])

    def fit(self, states: np.ndarray, actions: np.ndarray, start: int) -> None:
        """A few Newton steps on the decisions ``states``/``actions`` (a new ``start``: from zero)."""
        if start != self.start:
            self.theta, self.start = np.zeros((N_FEATURES, N_ACTIONS)), start
        f = features(states)
        y = np.zeros((len(actions), N_ACTIONS))
        y[np.arange(len(actions)), actions] = 1.0
        self.theta = _newton(f, y, self.theta, self.ridge, self.iterations)

    def state_dict(self) -> dict[str, Any]:
        """The weights (float64, as a nested list) and the first decision they were fitted from."""
        return {"theta": self.theta.tolist(), "start": self.start}

    def load_state_dict(self, state: dict[str, Any] | None) -> None:
        """Restore :meth:`state_dict`'s output (``None``: a state saved before the linear path)."""
        if state is None:
            self.theta, self.start = np.zeros((N_FEATURES, N_ACTIONS)), 0
            return
        self.theta = np.asarray(state["theta"], dtype=np.float64).reshape(N_FEATURES, N_ACTIONS)
        self.start = int(state["start"])


def combine(
    net: list[float], net_action: int, confidence: float, linear: np.ndarray
) -> tuple[list[float], int, float]:
    """The more confident of the two where they disagree: probabilities, action, confidence."""
    action, margin = _linear_winner(linear)
    if action != net_action and margin > confidence:
        return [float(q) for q in linear], action, min(1.0, margin)
    return net, net_action, confidence


def combined_action(net_action: int, confidence: float, linear: np.ndarray) -> int:
    """:func:`combine`'s action alone (for scoring the rest against the tree)."""
    action, margin = _linear_winner(linear)
    return action if action != net_action and margin > confidence else net_action


def _linear_winner(linear: np.ndarray) -> tuple[int, float]:
    """The linear path's action and its margin over the second most probable."""
    ranked = np.sort(linear)
    return int(linear.argmax()), float(ranked[-1] - ranked[-2])


def features(states: np.ndarray) -> np.ndarray:
    """The linear path's inputs: each state centred and scaled by ``SCALE``, and a constant 1."""
    x = (np.asarray(states, dtype=np.float64).reshape(-1, 3) - 0.5) * SCALE
    return np.hstack([x, np.ones((len(x), 1))])


def _value(f: np.ndarray, y: np.ndarray, theta: np.ndarray, ridge: float) -> tuple[float, np.ndarray]:
    """The penalised cross-entropy at ``theta`` and the probabilities it comes from."""
    z = f @ theta
    top = z.max(axis=1, keepdims=True)
    p = np.exp(z - top)
    total = p.sum(axis=1, keepdims=True)
    p /= total
    value = float((top + np.log(total)).sum() - (z * y).sum() + 0.5 * ridge * (theta * theta).sum())
    return value, p


def _newton(f: np.ndarray, y: np.ndarray, theta: np.ndarray, ridge: float, steps: int) -> np.ndarray:
    """``steps`` damped Newton steps, each halved until the objective falls enough (Armijo).

    The objective and the probabilities at the accepted point are the next step's start: each
    step evaluates the model once per trial of its line search (nearly always one), no more."""
    value, p = _value(f, y, theta, ridge)
    for _ in range(steps):
        grad = f.T @ (p - y) + ridge * theta
        step = np.linalg.solve(_hessian(f, p, ridge), grad.reshape(-1)).reshape(theta.shape)
        slope = float((grad * step).sum())  # the Newton decrement, squared
        if slope < 1e-9:
            break  # converged: nothing a step could gain
        a = 1.0
        while True:
            trial = theta - a * step
            trial_value, trial_p = _value(f, y, trial, ridge)
            if a <= 1e-4 or trial_value <= value - 1e-4 * a * slope:
                break
            a *= 0.5
        theta, value, p = trial, trial_value, trial_p
    return theta


def _hessian(f: np.ndarray, p: np.ndarray, ridge: float) -> np.ndarray:
    """The cross-entropy's Hessian in (feature, class) order, plus the ridge.

    It is the sum over decisions of (diag(p) - p p^T) ⊗ f f^T. With g = f ⊗ p per decision the
    p p^T part is g^T g, and the diag(p) part f^T g on the diagonal class blocks: two products."""
    g = (f[:, :, None] * p[:, None, :]).reshape(len(f), -1)  # (n, feature·class)
    hessian = -(g.T @ g)
    blocks = hessian.reshape(N_FEATURES, N_ACTIONS, N_FEATURES, N_ACTIONS)
    diagonal = (f.T @ g).reshape(N_FEATURES, N_FEATURES, N_ACTIONS).transpose(2, 0, 1)
    blocks[:, _DIAGONAL, :, _DIAGONAL] += diagonal
    hessian.flat[:: N_FEATURES * N_ACTIONS + 1] += ridge
    return hessian
