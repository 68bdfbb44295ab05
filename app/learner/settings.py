"""The sparc learner's knobs: one config, every knob a constructor parameter, grouped by part.

Each knob is declared once, with its default, the part of the learner it belongs to, the values it
accepts and what it does; ``docs/learners.md``'s knob table is :func:`knob_table`'s output (a test
keeps the two equal). The defaults are the ones measured there.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

PARTS: dict[str, str] = {
    "networks": "the network ensemble and its Adam (`ensemble.py`)",
    "replay": "the replay of decisions and its minibatches (`replay.py`)",
    "inputs": "the input standardiser (`inputs.py`)",
    "schedule": "how many updates a decision gets",
    "change": "the change detector (`change.py`) and what a detected change does",
    "drift": "the drift detector (`drift.py`)",
    "prior": "what becomes of earlier knowledge (`as_prior`, a detected change)",
    "linear": "the linear expert (`linear.py`)",
    "tree": "the tree expert (`tree.py`)",
}
"""The parts of the learner a knob can belong to, in the order the table lists them."""


def _positive(v: Any) -> bool:
    return v > 0


def _non_negative(v: Any) -> bool:
    return v >= 0


def _unit(v: Any) -> bool:
    return 0 <= v <= 1


def _half_open_unit(v: Any) -> bool:
    return 0 <= v < 1


def _shrink(v: Any) -> bool:
    return 0 < v <= 1


_WHAT: dict[Callable[[Any], bool], str] = {
    _positive: "positive",
    _non_negative: "non-negative",
    _unit: "in [0, 1]",
    _half_open_unit: "in [0, 1)",
    _shrink: "in (0, 1]",
}


def knob(default: Any, part: str, ok: Callable[[Any], bool] | None, doc: str) -> Any:
    """A config field: its default, its part, which values it accepts (``None``: a bool) and its doc."""
    return field(default=default, metadata={"part": part, "ok": ok, "doc": " ".join(doc.split())})


@dataclass(frozen=True, slots=True)
class SparcConfig:
    """The sparc learner's knobs (:func:`knob_table` lists them with their docs)."""

    # -- networks ----------------------------------------------------------------------------
    hidden: int = knob(
        32,
        "networks",
        _positive,
        "Hidden (ReLU) nodes of each member; the paper's nine are few for sharp boundaries.",
    )
    members: int = knob(
        5,
        "networks",
        _positive,
        "Networks in the ensemble; their disagreement lowers the confidence.",
    )
    learning_rate: float = knob(0.01, "networks", _positive, "Adam's step size.")
    beta1: float = knob(0.9, "networks", _half_open_unit, "Adam's first-moment decay.")
    beta2: float = knob(0.999, "networks", _half_open_unit, "Adam's second-moment decay.")
    eps: float = knob(1e-8, "networks", _positive, "Adam's denominator floor.")
    age_input: int = knob(
        100,
        "networks",
        _non_negative,
        "0: the networks see the three inputs. Else a fourth: while the drift detector fires "
        "(drift_on), a decision's age a (decisions kept after it) as -a / age_input, else 0; 0 when "
        "proposing: a drifting child's old decisions are explained by their age instead of "
        "outvoting the new ones, and the boundary is carried on where they point.",
    )
    init_scale: float = knob(
        1.0,
        "networks",
        _positive,
        "Weights and biases start uniform in ±init_scale / sqrt(fan_in) (PyTorch's default).",
    )
    # -- replay ------------------------------------------------------------------------------
    batch_size: int = knob(
        128,
        "replay",
        _positive,
        "Samples per member per update: the newest decision plus draws from past ones (all of them, once "
        "each, while there are no more than this).",
    )
    recent_share: float = knob(
        0.5,
        "replay",
        _unit,
        "Share of each minibatch drawn from the last recent_window decisions, the rest from all of them "
        "(by recency with a half_life): where the supervisor now wants something else, the recent "
        "decisions outvote the old ones.",
    )
    recent_window: int = knob(200, "replay", _positive, "How many of the last decisions count as recent.")
    half_life: int = knob(
        100,
        "replay",
        _non_negative,
        "While the child moves (moving_rate), the rest of each minibatch draws a decision of age a with "
        "weight 2^(-a / half_life) (0: every decision alike): a child who drifts slowly is followed, "
        "old decisions outvoting the current ones less.",
    )
    # -- inputs ------------------------------------------------------------------------------
    normalise: bool = knob(
        True,
        "inputs",
        None,
        "Standardise each input by the running mean and standard deviation (Welford) of the decisions "
        "seen, so the region where the child's states gather spans the inputs' range.",
    )
    std_floor: float = knob(
        0.02,
        "inputs",
        _positive,
        "Smallest standard deviation used to standardise (an input that barely moves is not blown up).",
    )
    # -- schedule ----------------------------------------------------------------------------
    update_every: int = knob(
        2,
        "schedule",
        _positive,
        "A regular update every update_every decisions (after a surprise the extra updates come at once).",
    )
    surprise_updates: int = knob(
        8,
        "schedule",
        _non_negative,
        "Extra updates, at once, when the executed action is not the one the networks proposed (above "
        "noisy_rate: only where they were sure).",
    )
    boost: int = knob(
        500,
        "schedule",
        _non_negative,
        "For this many decisions after a detected change, a regular update after every decision and "
        "boost_surprise_updates after a surprise.",
    )
    boost_surprise_updates: int = knob(32, "schedule", _non_negative, "surprise_updates during the boost.")
    forget_updates: int = knob(
        32,
        "schedule",
        _non_negative,
        "Updates right after a decision is forgotten (SparcLearner.forget): the best of 0, 8, 32 and 64 "
        "in bench/assist.py.",
    )
    # -- change ------------------------------------------------------------------------------
    change_surprises: int = knob(
        4,
        "change",
        _non_negative,
        "A change is detected when this many surprises fall within change_window decisions (0: never).",
    )
    change_confident_surprises: int = knob(
        2,
        "change",
        _non_negative,
        "A change is also detected when this many surprises in the window came at a confidence of at "
        "least change_confident (0: only change_surprises counts): after a change surprises come where "
        "the learner was sure, 2-3 decisions sooner.",
    )
    change_confident: float = knob(
        0.99,
        "change",
        _unit,
        "The confidence from which a surprise counts for change_confident_surprises.",
    )
    change_window: int = knob(
        10,
        "change",
        _positive,
        "The window of decisions in which the surprises signal a change.",
    )
    change_gap: int = knob(
        150,
        "change",
        _non_negative,
        "A change is detected only after a settled spell of this many decisions before the window (and "
        "this many after the start, the last change or as_prior).",
    )
    change_settled: float = knob(
        0.06,
        "change",
        _unit,
        "The largest share of surprises in the settled spell.",
    )
    supersede_radius: float = knob(
        0.5,
        "change",
        _non_negative,
        "On a surprise, prior decisions within this distance of it (standardised inputs) that chose "
        "another action leave the replay (0: never): where the new child contradicts the earlier "
        "children, its decision wins. 0.5 took a pretrained learner's first 100 steps from 8.0 / 6.9 / "
        "6.6 interventions to 8.0 / 6.2 / 6.0 (high / asymmetric / low, 20 seeds; from scratch 8.4 / "
        "7.0 / 6.5); a fresh learner has no prior decisions, so it is not touched.",
    )
    rate_window: int = knob(
        100,
        "schedule",
        _positive,
        "The surprise rate (the share of recent decisions that surprised the networks) is an "
        "exponential average over about this many decisions; noisy_rate and moving_rate read it.",
    )
    noisy_rate: float = knob(
        0.2,
        "schedule",
        _unit,
        "Above this surprise rate the child is seen through noise (or follows no rule the networks "
        "can draw): only a surprise that looks like a change (proposed at a confidence of at least "
        "change_confident) then gets surprise_updates; the others, near a boundary, would chase the "
        "noise (1: always surprise_updates).",
    )
    moving_rate: float = knob(
        1.0,
        "replay",
        _unit,
        "Above this surprise rate (a settled learner's is about 0.01, a drifting child's 0.03-0.05) "
        "the child is taken to be moving and the replay draws by recency (half_life); below it every "
        "decision alike (1: never, the default: 0.025 took a drifting child's last-200 rate from "
        "4.3 to 4.0 % and cost a pretrained learner about one intervention in 1000).",
    )
    # -- drift -------------------------------------------------------------------------------
    drift_on: float = knob(
        0.035,
        "drift",
        _unit,
        "The child is taken to drift (age_input) once the rate of overrides (the supervisor ran another "
        "action than the proposal; an exponential average over drift_window decisions) rises above "
        "this, after drift_warmup decisions (1: never): a settled child's is about 0.01, a drifting "
        "child's 0.04-0.05; 0.035 took the drifting child's last-200 rate from 4.30 to 2.68 % (20 "
        "seeds) and fired in 1 of the 60 own-child runs.",
    )
    drift_off: float = knob(
        0.0,
        "drift",
        _unit,
        "...and until the rate falls below this, at most drift_on (0: until a detected change or "
        "as_prior): what a detected drift turns on lowers the rate, it must not turn itself off.",
    )
    drift_window: int = knob(
        250,
        "drift",
        _positive,
        "The decisions the drift detector's rate averages over: longer than rate_window, so that a "
        "settled child's rate of about 1 % seldom looks like a drifting child's 4-5 %.",
    )
    drift_warmup: int = knob(
        400,
        "drift",
        _non_negative,
        "Decisions of a child (from the start, as_prior or a detected change) before a drift can be "
        "detected: a child being learnt is overridden often.",
    )
    # -- prior -------------------------------------------------------------------------------
    prior_strength: float = knob(
        20.0,
        "prior",
        _non_negative,
        "After as_prior the earlier children's decisions make up strength / (strength + new) of each "
        "minibatch, new counting the new child's decisions (after a detected change: none).",
    )
    prior_inputs: int = knob(
        10,
        "prior",
        _positive,
        "After as_prior the input statistics count for at most this many decisions (mean and deviation "
        "kept), so they follow the new child's states.",
    )
    change_inputs: int = knob(1, "prior", _positive, "prior_inputs after a detected change.")
    shrink: float = knob(
        0.3,
        "prior",
        _shrink,
        "After as_prior or a detected change the weights of both layers and the hidden biases are "
        "multiplied by this, the output biases by its square: the proposals stay, the confidence falls, "
        "the boundaries move as fast as a fresh network's.",
    )
    # -- linear ------------------------------------------------------------------------------
    linear_decisions: int = knob(
        300,
        "linear",
        _non_negative,
        "For this many of a child's first decisions (from the start or as_prior) a logistic model of them"
        " proposes beside the networks, the more confident of the two where they disagree (0: never).",
    )
    change_linear_decisions: int = knob(
        50,
        "linear",
        _non_negative,
        "linear_decisions after a detected change.",
    )
    linear_ridge: float = knob(
        1e-4,
        "linear",
        _positive,
        "The ridge penalty of that logistic model (on every weight, the inputs scaled to ±5).",
    )
    linear_iterations: int = knob(
        3,
        "linear",
        _positive,
        "Newton steps per fit (warm-started: the fit moves little per decision).",
    )
    linear_refit_every: int = knob(
        10,
        "linear",
        _positive,
        "A decision the model got right refits it only every this many decisions (a mistake at once).",
    )
    # -- tree --------------------------------------------------------------------------------
    tree_decisions: int = knob(
        300,
        "tree",
        _non_negative,
        "For this many of a child's first decisions a classification tree of them proposes ahead of the "
        "rest while it has made at most tree_slack more mistakes on the child than they (0: never, also "
        "after a change).",
    )
    change_tree_decisions: int = knob(500, "tree", _non_negative, "tree_decisions after a detected change.")
    change_tree_keep: int = knob(
        500,
        "tree",
        _non_negative,
        "After a detected change a second tree, of the new decisions and up to this many before the "
        "change that none of them contradicts, proposes while it has made fewer mistakes since the change"
        " (0: no such tree).",
    )
    change_tree_radius: float = knob(
        0.1,
        "tree",
        _non_negative,
        "An old decision is contradicted by a new one of another action within this distance on every "
        "input (raw inputs).",
    )
    tree_slack: int = knob(
        1,
        "tree",
        _non_negative,
        "How many more mistakes on the child than the rest the tree may have made and still propose (0, 1"
        " and 2 measured).",
    )
    tree_regrow_every: int = knob(
        10,
        "tree",
        _positive,
        "A decision the tree got right, outside every gap, regrows it only every this many decisions.",
    )
    tree_max_depth: int = knob(
        12,
        "tree",
        _positive,
        "Deeper nodes are leaves (the most frequent action): a bound on the cost per decision.",
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            value, ok = getattr(self, f.name), f.metadata["ok"]
            if ok is None:
                if not isinstance(value, bool):
                    raise ValueError(f"{f.name} must be true or false, got {value!r}")
                continue
            numeric = (int, float) if isinstance(f.default, float) else (int,)
            if isinstance(value, bool) or not isinstance(value, numeric) or not ok(value):
                kind = "a number" if isinstance(f.default, float) else "an integer"
                raise ValueError(f"{f.name} must be {kind} {_WHAT[ok]}, got {value!r}")
        if self.drift_off > self.drift_on:
            raise ValueError(f"drift_off must be at most drift_on ({self.drift_on}), got {self.drift_off!r}")

    @classmethod
    def from_saved(cls, saved: dict[str, Any]) -> SparcConfig:
        """The config of a saved state, written by this version or an earlier one (whose retired
        knobs are dropped or renamed: their defaults are this version's behaviour)."""
        renamed = {"change_boost": "boost", "change_boost_surprises": "boost_surprise_updates"}
        known = {f.name for f in fields(cls)}
        values = {renamed.get(k, k): v for k, v in saved.items()}
        values.setdefault("age_input", 0)  # saved before the age input: 3-input networks
        return cls(**{k: v for k, v in values.items() if k in known})


RETIRED: dict[str, str] = {
    "updates_per_step": "always 1: update_every sets how often the regular updates come",
    "change_strength": "always 0: after a detected change the old decisions are not drawn",
    "change_shrink": "one shrink for as_prior and a detected change (both were 0.3)",
    "strength, inputs, shrink (PriorSettings)": "prior_strength, prior_inputs, shrink",
}
"""Knobs of earlier versions and what became of them (``from_saved`` drops them)."""


def knob_table() -> str:
    """The markdown table of every knob: part, name, default, what it does."""
    lines = ["| part | knob | default | what it does |", "|---|---|---:|---|"]
    for part in PARTS:
        for f in fields(SparcConfig):
            if f.metadata["part"] == part:
                assert f.default is not MISSING
                lines.append(f"| {part} | `{f.name}` | {f.default!r} | {f.metadata['doc']} |")
    return "\n".join(lines)


if __name__ == "__main__":  # python -m app.learner.settings: the table for docs/learners.md
    print(knob_table())
