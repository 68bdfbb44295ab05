"""A decision-tree path beside the sparc learner's networks, while it is new to a child.

A supervisor's rule of thresholds splits the inputs along their axes; a classification tree grown
on a child's first decisions draws such regions from a few dozen of them, corners included, where
the networks are still far from them and a linear model cuts the corners diagonally. So for the
first ``SparcConfig.tree_decisions`` decisions of a child (from the start or
:meth:`~app.learner.sparc.SparcLearner.as_prior`; ``change_tree_decisions`` from a detected
change) the tree proposes, while it leads: it and the rest (the linear path with the networks)
are scored on each of the child's decisions (:meth:`TreeExpert.score`), and a rule that is not
thresholds hands the proposals back. After a change a second tree (``change_tree_keep``) also
grows on the old decisions the new ones do not contradict (:meth:`TreeExpert.grow`), and proposes
instead while it has made fewer mistakes since the change (:meth:`TreeExpert.kept_leads`).

The tree: CART with the Gini impurity, grown until every leaf holds one action (or its decisions
cannot be split: identical states, then the most frequent action, the lowest on a tie), each split
at the midpoint between the two neighbouring values it separates. Ties between splits go to the
lowest input, then the lowest threshold. numpy, float64, no randomness. It is regrown on the
child's decisions after one it got wrong or left open, and every ``regrow_every`` decisions;
which decisions it was grown on is part of the learner's state, so a restored learner proposes
the same.

Its confidence says where the decisions leave the boundary open: between the two neighbouring
values of a split (its *gap*) any threshold fits them equally, so at a distance ``d`` from the
midpoint of a gap of width ``w`` the confidence is ``2 d / w``, 1 outside every gap on the path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from app.domain import N_ACTIONS
from app.learner.replay import Replay


class Tree:
    """A grown tree: parallel lists per node (a leaf has ``feature == -1``)."""

    __slots__ = ("counts", "feature", "high", "left", "low", "right", "threshold")

    def __init__(self) -> None:
        self.feature: list[int] = []
        self.threshold: list[float] = []
        self.low: list[float] = []
        self.high: list[float] = []
        self.left: list[int] = []
        self.right: list[int] = []
        self.counts: list[np.ndarray] = []

    def _node(self, counts: np.ndarray) -> int:
        """A new leaf of these action counts (``_grow`` makes it a split); its index."""
        self.feature.append(-1)
        self.left.append(-1)
        self.right.append(-1)
        for values in (self.threshold, self.low, self.high):
            values.append(0.0)
        self.counts.append(counts)
        return len(self.feature) - 1

    def leaf(self, node: int, x: np.ndarray) -> tuple[int, float, int]:
        """The leaf of ``x``, its confidence, and the leaf across the least sure split."""
        confidence, other = 1.0, -1
        while self.feature[node] >= 0:
            f, t = self.feature[node], self.threshold[node]
            near, far = self.left[node], self.right[node]
            if x[f] > t:
                near, far = far, near
            width = self.high[node] - self.low[node]
            sure = min(1.0, 2.0 * abs(float(x[f]) - t) / width) if width > 0 else 1.0
            if sure < confidence:
                confidence, other = sure, far
            node = near
        return node, confidence, other


def grow(states: np.ndarray, actions: np.ndarray, max_depth: int = 12) -> Tree:
    """The CART tree of ``states`` ``(n, 3)`` labelled ``actions`` ``(n,)``, ``n >= 1``; nodes at
    ``max_depth`` are leaves (the most frequent action: a bound on the cost per decision)."""
    x = np.asarray(states, dtype=np.float64).reshape(-1, 3)
    y = np.eye(N_ACTIONS)[np.asarray(actions, dtype=np.int64)]
    if len(x) == 0:
        raise ValueError("a tree needs at least one decision")
    tree = Tree()
    _grow(tree, x, y, 0, max_depth)
    return tree


def _grow(tree: Tree, x: np.ndarray, y: np.ndarray, depth: int, max_depth: int) -> int:
    counts = y.sum(axis=0)
    node = tree._node(counts)
    if (counts > 0).sum() < 2 or depth >= max_depth:
        return node
    split = _best_split(x, y)
    if split is None:
        return node  # identical states, different actions: a leaf of the most frequent
    f, low, high = split
    t = 0.5 * (low + high)
    mask = x[:, f] <= t
    tree.feature[node], tree.threshold[node], tree.low[node], tree.high[node] = f, t, low, high
    tree.left[node] = _grow(tree, x[mask], y[mask], depth + 1, max_depth)
    tree.right[node] = _grow(tree, x[~mask], y[~mask], depth + 1, max_depth)
    return node


def _best_split(x: np.ndarray, y: np.ndarray) -> tuple[int, float, float] | None:
    """The split of least Gini impurity: (input, value below, value above), or None.

    Every input at once: ``order`` sorts each column, ``below[f, i]`` counts the actions of the
    rows left of a split after row ``i`` of column ``f``'s order."""
    n = len(x)
    order = np.argsort(x, axis=0, kind="stable")  # (n, inputs)
    values = np.take_along_axis(x, order, axis=0).T  # (inputs, n)
    below = np.cumsum(y[order.T], axis=1)[:, :-1]  # (inputs, n - 1, actions)
    above = y.sum(axis=0) - below
    n_left = np.arange(1, n, dtype=np.float64)
    # n * Gini summed over the two sides, less a constant: minimise -(Σ l²/nl + Σ r²/nr).
    score = -((below * below).sum(axis=2) / n_left + (above * above).sum(axis=2) / (n - n_left))
    score[values[:, 1:] <= values[:, :-1]] = np.inf  # no split between equal values
    best: tuple[float, int, int] | None = None
    for f, i in enumerate(np.argmin(score, axis=1).tolist()):
        if np.isfinite(score[f, i]) and (best is None or score[f, i] < best[0] - 1e-12):
            best = (float(score[f, i]), f, i)
    if best is None:
        return None
    _, f, i = best
    return f, float(values[f, i]), float(values[f, i + 1])


def tree_proposal(tree: Tree, x: np.ndarray) -> tuple[list[float], int, float]:
    """Probabilities, action and confidence at ``x``: the leaf's action; in a gap, the margin
    ``confidence`` over the action across the least sure split."""
    node, confidence, other = tree.leaf(0, np.asarray(x, dtype=np.float64).reshape(-1))
    action = _majority(tree.counts[node])
    probs = [0.0] * N_ACTIONS
    if other < 0:
        probs[action] = 1.0
        return probs, action, 1.0
    rival = _majority(tree.counts[tree.leaf(other, np.asarray(x, dtype=np.float64))[0]])
    probs[action] = 0.5 * (1.0 + confidence)
    probs[rival] += 0.5 * (1.0 - confidence)
    return probs, action, confidence


def _majority(counts: np.ndarray) -> int:
    return int(np.argmax(counts))  # the lowest action on a tie


@dataclass(slots=True)
class _Grown:
    """A tree and when it was last checked: at (first, decisions, clock), grown on ``grown``."""

    first: int
    decisions: int
    clock: int
    grown: int
    tree: Tree


@dataclass(slots=True)
class _Contradicted:
    """Which old decisions the new ones ``first:checked`` contradict (``moved``: clock - decisions,
    which a forgotten decision changes)."""

    first: int
    moved: int
    checked: int
    mask: np.ndarray


@dataclass(frozen=True, slots=True)
class Window:
    """Where the learner is with the current child, as the trees see it (``SparcLearner.phase``)."""

    first: int
    """The child's first decision in the replay."""
    decisions: int
    """Decisions kept."""
    clock: int
    """Decisions learnt from, ever."""
    length: int
    """For how many of the child's first decisions the tree is in play."""
    keeps_old: bool
    """Whether a kept tree competes (after a detected change, with ``change_tree_keep``)."""


class TreeExpert:
    """The young tree (and after a change the kept tree) over the replay's decisions, regrown
    when due, and the scores that say whether it proposes (:meth:`leads`)."""

    def __init__(
        self,
        replay: Replay,
        *,
        keep: int = 500,
        radius: float = 0.1,
        slack: int = 1,
        regrow_every: int = 10,
        max_depth: int = 12,
    ) -> None:
        self.replay = replay
        self.keep, self.radius, self.slack, self.regrow_every = keep, radius, slack, regrow_every
        self.max_depth = max_depth
        self.scores = [0, 0, 0, 0, 0]
        """(first, the tree's mistakes, the rest's, the kept tree's, the new decisions' tree's)."""
        self._tree: _Grown | None = None
        self._kept: _Grown | None = None
        self._contradicted: _Contradicted | None = None

    def current(self, w: Window) -> Tree | None:
        """The tree of the child's decisions while the learner is new to it (else None); with a
        kept tree, that one instead while it leads (:meth:`kept_leads`).

        Regrown only when the newest decision is one the tree got wrong or left open (in a gap)
        while it leads, and every ``regrow_every`` decisions: otherwise the tree would be much the
        same, and growing it is most of its cost (a tree that does not lead is only scored: on a
        noisy view of the child it loses the lead and would be regrown after every third
        decision). Which decisions it was grown on is part of the state."""
        if not 0 < w.decisions - w.first < w.length:
            return None
        leads = self.leads(w.first)
        self._tree = self._regrown(self._tree, w, keep=False, leads=leads)
        if not w.keeps_old:
            return self._tree.tree
        self._kept = self._regrown(self._kept, w, keep=True, leads=leads)
        return self._kept.tree if self.kept_leads() else self._tree.tree

    def _regrown(self, cached: _Grown | None, w: Window, *, keep: bool, leads: bool) -> _Grown:
        first, n, clock = w.first, w.decisions, w.clock
        if cached is not None and (cached.first, cached.decisions, cached.clock) == (first, n, clock):
            return cached
        if (
            cached is not None
            and (cached.first, cached.decisions, cached.clock) == (first, n - 1, clock - 1)
            and (n - first) % self.regrow_every
        ):
            newest = self.replay.rows(n - 1, n)[0]
            _, action, confidence = tree_proposal(cached.tree, newest[:3])
            if not leads or (action == int(newest[3:].argmax()) and confidence >= 1.0):
                return _Grown(first, n, clock, cached.grown, cached.tree)
        return _Grown(first, n, clock, n, self.grow(first, n, keep=keep, moved=clock - n))

    def grow(self, first: int, n: int, *, keep: bool = False, moved: int = 0) -> Tree:
        """The tree of the decisions ``first:n``; ``keep``: also of up to ``keep`` decisions
        before them that none of them contradicts (one of another action within ``radius`` on
        every input). ``moved``: the learner's clock less its decisions (what a forgotten one
        changes), the key of the contradicted decisions already checked."""
        rows = self.replay.rows(first, n)
        if keep:
            old = self.replay.rows(max(0, first - self.keep), first)
            rows = np.concatenate([old[~self._contradicted_mask(old, first, n, moved)], rows])
        return grow(rows[:, :3], rows[:, 3:].argmax(axis=1), self.max_depth)

    def _contradicted_mask(self, old: np.ndarray, first: int, n: int, moved: int) -> np.ndarray:
        """Which ``old`` decisions one of ``first:n`` contradicts. A contradicted one stays so as
        decisions are added, so only those not yet checked are compared (afresh after a forgotten
        decision: ``moved`` changed)."""
        c = self._contradicted
        start, mask = first, np.zeros(len(old), dtype=bool)
        if (
            c is not None
            and (c.first, c.moved) == (first, moved)
            and c.checked <= n
            and len(c.mask) == len(old)
        ):
            start, mask = c.checked, c.mask.copy()
        new = self.replay.rows(start, n)
        near = np.abs(old[:, None, :3] - new[None, :, :3]).max(axis=2) < self.radius
        mask |= (near & (old[:, 3:].argmax(axis=1)[:, None] != new[:, 3:].argmax(axis=1)[None, :])).any(
            axis=1
        )
        self._contradicted = _Contradicted(first, moved, n, mask)
        return mask

    def forget_checks(self) -> None:
        """Check the old decisions against the new ones afresh (what a forgotten decision does)."""
        self._contradicted = None

    def score(self, w: Window, x: np.ndarray, wanted: int, other: int) -> None:
        """Count the tree's mistake and the other side's (``other``: the linear path with the
        networks, or the networks alone) on the newest decision, each as it would have proposed
        it; with a kept tree also its mistake and the new decisions' tree's (:meth:`kept_leads`).

        Both are counted from the child's first decision (:meth:`leads`): the tree's shape suits
        a rule of thresholds on the inputs, and a rule that is not one (a diagonal boundary) is
        drawn as a staircase that the linear path draws better; the counts say which it is."""
        s, first = self.scores, w.first
        if s[0] != first:
            s[:] = [first, 0, 0, 0, 0]
        tree = self._tree.tree if self._tree is not None and self._tree.first == first else None
        kept = None
        if w.keeps_old and self._kept is not None and self._kept.first == first:
            kept = self._kept.tree
        chosen = kept if kept is not None and self.kept_leads() else tree
        s[1] += int((tree_proposal(chosen, x)[1] if chosen is not None else other) != wanted)
        s[2] += int(other != wanted)
        if kept is not None:
            s[3] += int(tree_proposal(kept, x)[1] != wanted)
            s[4] += int((tree_proposal(tree, x)[1] if tree is not None else other) != wanted)

    def kept_leads(self) -> bool:
        """Whether the kept tree proposes: it has made fewer mistakes since the change than the
        tree of the new decisions alone (on a tie the new decisions' tree)."""
        return bool(self.scores[3] < self.scores[4])

    def leads(self, first: int) -> bool:
        """Whether the tree proposes: it has made at most ``slack`` more mistakes on this child
        than the other side."""
        start, tree_mistakes, other_mistakes = self.scores[:3]
        return bool(start != first or tree_mistakes <= other_mistakes + self.slack)

    def state_dict(self, keeps_old: bool) -> dict[str, Any] | None:
        """What :meth:`current` last used: at which (first, decisions, clock), grown on how many
        (the kept tree: ``kept``, the same but for how many), and the scores."""
        young: dict[str, Any] = {"young": list(self.scores)}
        t = self._tree
        if t is None:
            return young if any(self.scores) else None
        k = self._kept
        extra = {"kept": [k.first, k.decisions, k.clock, k.grown]} if k is not None and keeps_old else {}
        return {
            "first": t.first,
            "decisions": t.decisions,
            "clock": t.clock,
            "grown": t.grown,
            **young,
            **extra,
        }

    def load_state_dict(self, state: dict[str, Any] | None, moved: int) -> None:
        """Regrow the trees :meth:`state_dict` describes from the restored replay (None: none;
        ``moved``: the learner's clock less its decisions)."""
        self._tree = self._kept = self._contradicted = None
        s = state or {}
        self.scores = ([int(v) for v in s.get("young", [])] + [0] * 5)[:5]
        first, grown, n = int(s.get("first", 0)), int(s.get("grown", 0)), self.replay.decisions
        if first < grown <= n:  # else stale (a decision forgotten since): regrown when due
            tree = self.grow(first, grown, moved=moved)
            self._tree = _Grown(first, int(s["decisions"]), int(s["clock"]), grown, tree)
        kept = [int(v) for v in s.get("kept", [])]
        if kept and kept[0] < kept[3] <= n:
            tree = self.grow(kept[0], kept[3], keep=True, moved=moved)
            self._kept = _Grown(kept[0], kept[1], kept[2], kept[3], tree)
