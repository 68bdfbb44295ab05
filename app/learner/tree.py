"""A decision-tree path beside the sparc learner's networks, while it is new to a child.

A supervisor's rule of thresholds splits the inputs along their axes; a classification tree grown
on a child's first decisions draws such regions from a few dozen of them, corners included, where
the networks are still far from them and a linear model cuts the corners diagonally. So for the
first ``SparcConfig.tree_decisions`` decisions of a child (from the start or
:meth:`~app.learner.sparc.SparcLearner.as_prior`; ``change_tree_decisions`` from a detected
change) the tree proposes, while it leads: it and the rest (the linear path with the networks)
are scored on each of the child's decisions (:func:`score_young`), and a rule that is not
thresholds hands the proposals back. After a change a second tree (``change_tree_keep``) also
grows on the old decisions the new ones do not contradict (:func:`grow_young`), and proposes
instead while it has made fewer mistakes since the change (:func:`kept_leads`).

The tree: CART with the Gini impurity, grown until every leaf holds one action (or its decisions
cannot be split: identical states, then the most frequent action, the lowest on a tie), each split
at the midpoint between the two neighbouring values it separates. Ties between splits go to the
lowest input, then the lowest threshold. numpy, float64, no randomness. It is regrown on the
child's decisions after one it got wrong or left open, and every ``REGROW_EVERY`` decisions;
which decisions it was grown on is part of the learner's state, so a restored learner proposes
the same.

Its confidence says where the decisions leave the boundary open: between the two neighbouring
values of a split (its *gap*) any threshold fits them equally, so at a distance ``d`` from the
midpoint of a gap of width ``w`` the confidence is ``2 d / w``, 1 outside every gap on the path.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from app.domain import N_ACTIONS

MAX_DEPTH = 12
"""Deeper nodes become leaves (the most frequent action): a bound on the cost per decision."""
REGROW_EVERY = 10
"""A decision the tree got right, outside every gap, regrows it only every this many decisions."""
SLACK = 1
"""The tree proposes while it has made at most this many more mistakes on the child than the
linear path with the networks (``docs/learners.md``: 0, 1 and 2 measured)."""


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


def grow(states: np.ndarray, actions: np.ndarray) -> Tree:
    """The CART tree of ``states`` ``(n, 3)`` labelled ``actions`` ``(n,)``, ``n >= 1``."""
    x = np.asarray(states, dtype=np.float64).reshape(-1, 3)
    y = np.eye(N_ACTIONS)[np.asarray(actions, dtype=np.int64)]
    if len(x) == 0:
        raise ValueError("a tree needs at least one decision")
    tree = Tree()
    _grow(tree, x, y, 0)
    return tree


def _grow(tree: Tree, x: np.ndarray, y: np.ndarray, depth: int) -> int:
    counts = y.sum(axis=0)
    node = tree._node(counts)
    if (counts > 0).sum() < 2 or depth >= MAX_DEPTH:
        return node
    split = _best_split(x, y)
    if split is None:
        return node  # identical states, different actions: a leaf of the most frequent
    f, low, high = split
    t = 0.5 * (low + high)
    mask = x[:, f] <= t
    tree.feature[node], tree.threshold[node], tree.low[node], tree.high[node] = f, t, low, high
    tree.left[node] = _grow(tree, x[mask], y[mask], depth + 1)
    tree.right[node] = _grow(tree, x[~mask], y[~mask], depth + 1)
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


def tree_window(learner: Any) -> int:
    """For how many of a child's first decisions the tree is in play (after a detected change:
    ``change_tree_decisions``; ``tree_decisions = 0``: never)."""
    c = learner.config
    return c.change_tree_decisions if learner.changes and c.tree_decisions else c.tree_decisions


def young_tree(learner: Any) -> Tree | None:
    """The tree of the child's decisions while the learner is new to it (else None); after a
    detected change with ``change_tree_keep``, the kept tree instead while it leads (:func:`kept_leads`).

    Regrown only when the newest decision is one the tree got wrong or left open (in a gap),
    and every ``REGROW_EVERY`` decisions: otherwise the tree would be much the same, and growing
    it is most of its cost. Which decisions it was grown on is part of the learner's state
    (:func:`tree_state`), so a restored learner has the same tree."""
    if not 0 < learner.decisions - learner._prior < tree_window(learner):
        return None
    tree = _regrown(learner, "_tree_cache", keep=False)
    if not keeps_old(learner):
        return tree
    kept = _regrown(learner, "_kept_cache", keep=True)
    return kept if kept_leads(learner) else tree


def _regrown(learner: Any, cache: str, *, keep: bool) -> Tree:
    """The tree of ``learner.<cache>``: (first, decisions, clock, grown on, tree), regrown when due."""
    n, first, clock = learner.decisions, learner._prior, learner.clock
    cached = getattr(learner, cache)
    if cached is not None and cached[:3] == (first, n, clock):
        return cached[4]
    newest = learner._replay_np[n - 1]
    if cached is not None and cached[:3] == (first, n - 1, clock - 1) and (n - first) % REGROW_EVERY:
        _, action, confidence = tree_proposal(cached[4], newest[:3])
        if action == int(newest[3:].argmax()) and confidence >= 1.0:
            setattr(learner, cache, (first, n, clock, cached[3], cached[4]))
            return cached[4]
    setattr(learner, cache, (first, n, clock, n, grow_young(learner, first, n, keep=keep)))
    return getattr(learner, cache)[4]


def keeps_old(learner: Any) -> bool:
    """Whether a kept tree (the new decisions and the old ones they do not contradict) competes:
    after a detected change, whose prior decisions have strength 0 (``as_prior``'s have not: a
    retrained learner's earlier children differ more)."""
    c = learner.config
    return bool(learner.changes and c.change_tree_keep and learner._prior and learner._prior_strength == 0.0)


def grow_young(learner: Any, first: int, n: int, *, keep: bool = False) -> Tree:
    """The tree of the child's decisions ``first:n``; ``keep``: also of up to ``change_tree_keep``
    decisions before them that none of them contradicts (one of another action within
    ``change_tree_radius`` on every input)."""
    rows = learner._replay_np[first:n]
    if keep:
        old = learner._replay_np[max(0, first - learner.config.change_tree_keep) : first]
        rows = np.concatenate([old[~_contradicted(learner, old, first, n)], rows])
    return grow(rows[:, :3], rows[:, 3:].argmax(axis=1))


def _contradicted(learner: Any, old: np.ndarray, first: int, n: int) -> np.ndarray:
    """Which ``old`` decisions one of ``first:n`` contradicts. A contradicted one stays so as
    decisions are added, so only those not yet checked are compared (``_kept_mask``, a cache of
    the same result; afresh after a forgotten decision: ``clock - decisions`` moved)."""
    key, cached = (first, learner.clock - learner.decisions), learner._kept_mask
    start, mask = first, np.zeros(len(old), dtype=bool)
    if cached is not None and cached[:2] == key and cached[2] <= n and len(cached[3]) == len(old):
        start, mask = cached[2], cached[3].copy()
    new = learner._replay_np[start:n]
    near = np.abs(old[:, None, :3] - new[None, :, :3]).max(axis=2) < learner.config.change_tree_radius
    mask |= (near & (old[:, 3:].argmax(axis=1)[:, None] != new[:, 3:].argmax(axis=1)[None, :])).any(axis=1)
    learner._kept_mask = (*key, n, mask)
    return mask


def score_young(learner: Any, x: np.ndarray, wanted: int, other: int) -> None:
    """Count the tree's mistake and the other side's (``other``: the linear path with the networks,
    or the networks alone) on the newest decision, each as it would have proposed it; with a kept
    tree also its mistake and the new decisions' tree's, which :func:`kept_leads` compares.

    Both are counted from the child's first decision (:func:`tree_leads`): the tree's shape suits a
    rule of thresholds on the inputs, and a rule that is not one (a diagonal boundary) is drawn
    as a staircase that the linear path draws better; the counts say which this child's is."""
    young, first = learner._young, learner._prior
    if young[0] != first:
        young[:] = [first, 0, 0, 0, 0]
    tree, kept = _of(learner._tree_cache, first), None
    if keeps_old(learner):
        kept = _of(learner._kept_cache, first)
    chosen = kept if kept is not None and kept_leads(learner) else tree
    young[1] += int((tree_proposal(chosen, x)[1] if chosen is not None else other) != wanted)
    young[2] += int(other != wanted)
    if kept is not None:
        young[3] += int(tree_proposal(kept, x)[1] != wanted)
        young[4] += int((tree_proposal(tree, x)[1] if tree is not None else other) != wanted)


def _of(cached: Any, first: int) -> Tree | None:
    return cached[4] if cached is not None and cached[0] == first else None


def kept_leads(learner: Any) -> bool:
    """Whether the kept tree proposes: it has made fewer mistakes since the change than the tree of
    the new decisions alone (on a tie the new decisions' tree: ``docs/learners.md``)."""
    return bool(learner._young[3] < learner._young[4])


def tree_leads(learner: Any) -> bool:
    """Whether the tree proposes: it has made no more mistakes on this child than the other side."""
    first, tree_mistakes, other_mistakes = learner._young[:3]
    return bool(first != learner._prior or tree_mistakes <= other_mistakes + SLACK)


def tree_state(learner: Any) -> dict[str, Any] | None:
    """What :func:`young_tree` last used: at which (first, decisions, clock), grown on how many
    (the kept tree: ``kept``, the same but for how many)."""
    cached, kept, young = learner._tree_cache, learner._kept_cache, {"young": list(learner._young)}
    if cached is None:
        return young if any(learner._young) else None
    first, n, clock, grown, _ = cached
    extra = {"kept": list(kept[:4])} if kept is not None and keeps_old(learner) else {}
    return {"first": first, "decisions": n, "clock": clock, "grown": grown, **young, **extra}


def load_tree_state(learner: Any, state: dict[str, Any] | None) -> None:
    """Regrow the trees :func:`tree_state` describes from the restored replay (None: no tree)."""
    learner._tree_cache = learner._kept_cache = learner._kept_mask = None
    s = state or {}
    learner._young = ([int(v) for v in s.get("young", [])] + [0] * 5)[:5]
    first, grown = int(s.get("first", 0)), int(s.get("grown", 0))
    if first < grown <= learner.decisions:  # else stale (a decision forgotten since): regrown when due
        tree = grow_young(learner, first, grown)
        learner._tree_cache = (first, int(s["decisions"]), int(s["clock"]), grown, tree)
    kept = [int(v) for v in s.get("kept", [])]
    if kept and kept[0] < kept[3] <= learner.decisions:
        learner._kept_cache = (*kept, grow_young(learner, kept[0], kept[3], keep=True))
