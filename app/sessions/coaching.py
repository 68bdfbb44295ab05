"""Coaching: what an expert would have done at each step, and a trainee's scorecard.

In simulation the truth is known: the child's own rule (its thresholds) says which action helps
in each state, and the paper's supervisor follows it (``app.supervisor.paper_rule``): encourage
below the motivation threshold, else wave below the engagement threshold, else propose. That
rule with the child's thresholds is the *expert*. A real child has no such rule; every view that
shows the expert says so.

Everything here is derived from a session's stored settings and decision log, so sessions stored
before these views existed get scorecards too. Nothing here writes.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from app.domain import Action, DecisionKind, DecisionQuality, SessionSpec
from app.engine import Interaction, StepRecord, run
from app.learner.base import Learner
from app.sessions.attended import LeftOut, counts_as_persons, persons_steps
from app.sessions.build import initial_interaction, resume_interaction
from app.store import SessionInfo, Store
from app.supervisor import ScriptedSupervisor, paper_rule

#: The early steps, where a trainee and a fresh learner are both still finding their way.
EARLY_STEPS = 100
#: A grid of this many values per axis samples the states a child can be in (robot agreement).
GRID = 21
#: Said wherever the expert is shown.
SIMULATION_ONLY = "the expert is the simulated child's own rule; a real child has no such rule"
NO_EXPERT = "an observed child has no expert (no rule of theirs is known): nothing is scored against one"


def expert_action(state: Sequence[float], spec: SessionSpec) -> Action:
    """What the expert (the child's own rule) would have done in ``state``: computed here only,
    for the live layer to store with each step (``Store.append_step(expert=...)``) and for
    everything that shows it."""
    return paper_rule(state, *spec.thresholds)


def expert_actions(
    spec: SessionSpec, states: Sequence[Sequence[float]], stored: Sequence[Action | None]
) -> list[Action]:
    """The expert's choice at each step: as stored (``Store.expert_actions``), or, for a step
    stored without it (before coaching, or by a batch run), from its state."""
    if len(stored) != len(states):
        raise ValueError(f"{len(stored)} expert actions for {len(states)} steps")
    return [expert_action(state, spec) if e is None else e for state, e in zip(states, stored, strict=True)]


def quality(record: StepRecord, expert: Action) -> DecisionQuality:
    """How a step's decision compares with the expert's choice.

    ``right``: what ran was the expert's. ``accepted_wrong``: a wrong proposal ran (accepted, or
    let run by the countdown). ``overrode_right``: a right proposal was overridden.
    ``chose_wrong``: a wrong proposal was overridden with another wrong action.
    """
    return quality_of(record.proposed_action, record.executed_action, expert)


def quality_of(proposed: Action, executed: Action, expert: Action) -> DecisionQuality:
    """:func:`quality` from the three actions of a step (the export reads them as columns)."""
    if executed == expert:
        return DecisionQuality.RIGHT
    if executed == proposed:
        return DecisionQuality.ACCEPTED_WRONG
    if proposed == expert:
        return DecisionQuality.OVERRODE_RIGHT
    return DecisionQuality.CHOSE_WRONG


@dataclass(frozen=True, slots=True)
class CoachedStep:
    """One step with the expert's choice beside it."""

    record: StepRecord
    expert_action: Action
    quality: DecisionQuality

    @property
    def step(self) -> int:
        return self.record.step


def coach(
    records: Sequence[StepRecord], spec: SessionSpec, experts: Sequence[Action | None] | None = None
) -> list[CoachedStep]:
    """Every step of a log with the expert's choice (``experts``: as stored,
    ``Store.expert_actions``; else, or where not stored, derived) and the decision's quality."""
    states = [r.state for r in records]
    chosen = expert_actions(spec, states, [None] * len(records) if experts is None else experts)
    return [CoachedStep(r, e, quality(r, e)) for r, e in zip(records, chosen, strict=True)]


def explain(step: CoachedStep, spec: SessionSpec) -> str:
    """In words: what the expert would have done at this step, and why."""
    _p, engagement, motivation = step.record.state
    m_threshold, e_threshold = spec.thresholds
    expert = step.expert_action
    if expert is Action.ENCOURAGEMENT:
        why = f"motivation {motivation:.3f} is below {m_threshold:g}"
    elif expert is Action.WAVING:
        why = f"engagement {engagement:.3f} is below {e_threshold:g}"
    else:
        why = (
            f"motivation {motivation:.3f} and engagement {engagement:.3f} are at or above "
            f"{m_threshold:g} and {e_threshold:g}"
        )
    verb = {Action.ENCOURAGEMENT: "encouraged", Action.WAVING: "waved", Action.PROPOSITION: "proposed"}
    if step.quality is DecisionQuality.RIGHT:
        return f"Right: the expert would have {verb[expert]} too ({why})."
    return f"The expert would have {verb[expert]}: {why}."


@dataclass(frozen=True, slots=True)
class Timing:
    """Response times of one kind of decision (ms)."""

    count: int
    median_ms: float | None
    p90_ms: float | None


@dataclass(frozen=True, slots=True)
class Scorecard:
    """How a supervised session compares with the expert (``docs/coaching.md``)."""

    steps: int
    agreement: float | None
    """Share of steps where what ran was the expert's choice (``None``: an observed child, no expert)."""
    agreement_early: float | None
    """The same over the first ``EARLY_STEPS`` steps (``None`` for an empty session)."""
    agreement_late: float | None
    """The same after them (``None`` if the session is not longer)."""
    errors: dict[DecisionQuality, list[int]] = field(default_factory=dict)
    """The steps of each kind of error."""
    accepted: Timing = Timing(0, None, None)
    overridden: Timing = Timing(0, None, None)
    final_performance: float | None = None
    expert_final_performance: float | None = None
    """The child's final performance under the expert, same child, seed and number of steps."""
    robot_agreement: float | None = None
    """How often the learner's final policy proposes the expert's action over the child's states."""
    note: str = SIMULATION_ONLY
    left_out: tuple[LeftOut, ...] = ()
    """The steps not counted as the person's, by reason (:mod:`app.sessions.attended`): ``steps``
    and every figure above but the final performances count only the others."""


def _share(steps: Sequence[CoachedStep]) -> float | None:
    if not steps:
        return None
    return sum(s.quality is DecisionQuality.RIGHT for s in steps) / len(steps)


def _timing(records: Sequence[StepRecord], kind: DecisionKind) -> Timing:
    times = [r.response_time_ms for r in records if r.decision is kind and r.response_time_ms is not None]
    if not times:
        return Timing(sum(r.decision is kind for r in records), None, None)
    return Timing(len(times), float(np.median(times)), float(np.percentile(times, 90)))


def scorecard(
    records: Sequence[StepRecord],
    spec: SessionSpec,
    *,
    expert: Sequence[StepRecord] = (),
    learner: Learner | None = None,
    experts: Sequence[Action | None] | None = None,
) -> Scorecard:
    """The scorecard of a session's log; ``expert`` is :func:`expert_run`'s log of the same
    child, ``learner`` the session's learner at the end, ``experts`` the stored expert's choices
    (all optional). Only the steps that count as the person's are scored
    (:func:`~app.sessions.attended.counts_as_persons`); the others are listed in ``left_out``."""
    mine = [i for i, r in enumerate(records) if counts_as_persons(r)]
    _kept, left_out = persons_steps(records)
    if spec.observed:  # no expert: the rows that compare with one are absent, not zero
        decided = [records[i] for i in mine]
        return Scorecard(
            steps=len(decided),
            agreement=None,
            agreement_early=None,
            agreement_late=None,
            accepted=_timing(decided, DecisionKind.ACCEPTED),
            overridden=_timing(decided, DecisionKind.OVERRIDDEN),
            final_performance=records[-1].state_after[0] if records else None,
            note=NO_EXPERT,
            left_out=left_out,
        )
    steps = coach([records[i] for i in mine], spec, None if experts is None else [experts[i] for i in mine])
    decided = [s.record for s in steps]
    errors: dict[DecisionQuality, list[int]] = {
        k: [s.step for s in steps if s.quality is k]
        for k in DecisionQuality
        if k is not DecisionQuality.RIGHT
    }
    return Scorecard(
        steps=len(steps),
        agreement=_share(steps) or 0.0,
        agreement_early=_share(steps[:EARLY_STEPS]),
        agreement_late=_share(steps[EARLY_STEPS:]),
        errors=errors,
        accepted=_timing(decided, DecisionKind.ACCEPTED),
        overridden=_timing(decided, DecisionKind.OVERRIDDEN),
        final_performance=records[-1].state_after[0] if records else None,
        expert_final_performance=expert[-1].state_after[0] if expert else None,
        robot_agreement=None if learner is None else robot_agreement(learner, spec),
        left_out=left_out,
    )


def expert_run(start: Interaction, spec: SessionSpec, steps: int) -> list[StepRecord]:
    """The session's child and learner as they started (``start``: the session's initial
    interaction), supervised by the expert for ``steps`` steps, headless and deterministic."""
    expert = ScriptedSupervisor(*spec.thresholds)
    return run(start.env, start.learner, expert, steps, seed=spec.seed, condition=spec.condition)


@dataclass(frozen=True, slots=True)
class SessionReview:
    """What the review of a stored session is drawn from, read and computed once."""

    info: SessionInfo
    records: list[StepRecord]
    coached: list[CoachedStep]
    learner: Learner
    """The session's learner at the end (the map and the robot's agreement)."""
    scorecard: Scorecard


def review_session(store: Store, session_id: str) -> SessionReview:
    """A stored session's log with the expert's choices, its final learner and its scorecard
    (the expert's run of the same child and seed is rerun headless: the slow part)."""
    info = store.get_session(session_id)
    records = store.steps(session_id)
    experts: list[Action | None] | None = store.expert_actions(session_id)[: len(records)]
    if experts is not None and len(experts) < len(records):  # a step landed between the reads
        experts = None
    learner = resume_interaction(store, session_id).learner
    if info.spec.observed:  # a real child: no expert to run, nothing to coach against
        return SessionReview(info, records, [], learner, scorecard(records, info.spec))
    expert = expert_run(initial_interaction(store, info), info.spec, len(records)) if records else []
    card = scorecard(records, info.spec, expert=expert, learner=learner, experts=experts)
    return SessionReview(info, records, coach(records, info.spec, experts), learner, card)


def session_scorecard(store: Store, session_id: str) -> Scorecard:
    """A stored session's scorecard: its log, the expert's run of the same child, its learner."""
    return review_session(store, session_id).scorecard


def state_grid(performance: float | Sequence[float] | np.ndarray, n: int = GRID) -> np.ndarray:
    """States over the engagement x motivation plane: shape (len(performance) * n * n, 3)."""
    levels = np.linspace(0.0, 1.0, n)
    perf = np.atleast_1d(np.asarray(performance, dtype=np.float64))
    p, e, m = np.meshgrid(perf, levels, levels, indexing="ij")
    return np.stack([p.ravel(), e.ravel(), m.ravel()], axis=1).astype(np.float32)


def policy(learner: Learner, states: np.ndarray) -> np.ndarray:
    """The learner's proposed action for each state, asked of a copy (proposing may move a
    learner's random generator; the learner given is left as it was)."""
    probe = copy.deepcopy(learner)
    return np.array([int(probe.propose(s).action) for s in states])


def robot_agreement(learner: Learner, spec: SessionSpec, n: int = GRID) -> float:
    """How often the learner proposes what the expert would do, over the child's states.

    The states are a grid over engagement x motivation at five levels of performance; the
    agreement is the mean over the expert's three regions of the share of each region where the
    learner agrees (a balanced accuracy), so that a learner that always encourages scores a
    third on a child whose motivation threshold is high, not the 90 % of the plane that lies
    below that threshold.
    """
    states = state_grid(np.linspace(0.1, 0.9, 5), n)
    expert = np.array([int(expert_action(s, spec)) for s in states])
    agrees = policy(learner, states) == expert
    return float(np.mean([agrees[expert == a].mean() for a in np.unique(expert)]))
