"""Simulate a study before running it: virtual participants through the same protocol, headless.

Each virtual participant is a :class:`~app.supervisor.PersonSupervisor` (the paper's rule at a
person's pace, with a person's errors) whose skill is drawn once per participant:

- ``error_p`` (a slip to another action) from Beta(2, 38): mean 5 %, most between 1 and 11 %;
- ``t0_ms`` (seeing the proposal and pressing a key) from Normal(400, 60) ms, at least 250;
- ``attention_ms`` (turning from the child to the screen) from LogNormal with median 550 ms and
  sigma 0.35 (most between 300 and 1000 ms).

They meet the study's conditions in the order the balanced Latin square gives participant k; each
session is the condition's settings (``design.spec_of``: ``wizard`` is the ``sparc`` learner
watching, nothing proposed) run by the engine step by step, the countdown policy's window given to
the person before each proposal (a response after it is a miss: the proposal runs). The practice
is skipped (a virtual person does not learn from it) and nobody answers the questionnaire (TLX is
empty). The rows are the same :class:`~app.studies.analysis.ResultRow` as a real study's.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace

import numpy as np

from app.engine import StepRecord
from app.sessions.build import build_interaction
from app.sessions.countdown import window_for
from app.studies.analysis import ResultRow, paired, power
from app.studies.design import StudyDesign, code_of, spec_of
from app.studies.results import StudyResults, result_row, simulated_time_s
from app.supervisor import PersonSupervisor, ScriptedSupervisor


@dataclass(frozen=True, slots=True)
class VirtualParticipant:
    """A simulated person's skill, drawn once."""

    code: str
    number: int
    error_p: float
    t0_ms: float
    attention_ms: float
    seed: int


def draw_participants(n: int, seed: int = 0) -> list[VirtualParticipant]:
    """``n`` virtual participants with a spread of skill (the distributions above)."""
    rng = np.random.default_rng(seed)
    people = []
    for k in range(n):
        error_p = float(rng.beta(2.0, 38.0))
        t0 = max(250.0, float(rng.normal(400.0, 60.0)))
        attention = float(rng.lognormal(np.log(550.0), 0.35))
        people.append(VirtualParticipant(code_of(k), k, error_p, t0, attention, seed * 100_003 + k))
    return people


def run_session(design: StudyDesign, condition: str, person: VirtualParticipant, position: int) -> ResultRow:
    """One virtual participant's session in one condition, through the engine."""
    template = design.condition(condition)
    spec = replace(
        spec_of(template, f"{design.name} · {person.code} · {condition}"),
        seed=person.seed * 31 + position,
    )
    interaction = build_interaction(spec)
    thresholds = spec.thresholds
    supervisor = PersonSupervisor(
        ScriptedSupervisor(*thresholds),
        error_p=person.error_p,
        t0_ms=person.t0_ms,
        attention_ms=person.attention_ms,
        seed=spec.seed,
    )
    records: list[StepRecord] = []
    wizard = template.learner == "wizard"
    for _ in range(template.steps):
        proposal = interaction.propose()
        window = None if wizard else window_for(spec, float(proposal.confidence))
        supervisor.window_s = window
        answer = supervisor(interaction.observation, int(proposal.action))
        records.append(replace(interaction.decide(answer), window_s=window))
    return result_row(
        person.code, condition, position, spec, records, time_to_finish_s=simulated_time_s(records)
    )


def simulate(
    design: StudyDesign, participants: int, *, seed: int = 0, progress: Callable[[], None] | None = None
) -> StudyResults:
    """The study's results with ``participants`` virtual participants (``progress`` per session)."""
    rows = []
    orders = {}
    for person in draw_participants(participants, seed):
        order = design.order_of(person.number)
        orders[person.code] = order
        for position, condition in enumerate(order, start=1):
            rows.append(run_session(design, condition, person, position))
            if progress is not None:
                progress()
    return StudyResults(design, rows, orders)


@dataclass(frozen=True, slots=True)
class PowerAnswer:
    """Participants needed for the target power on one measure between two conditions."""

    measure: str
    a: str
    b: str
    needed: int | None
    """``None``: more than ``max_n``."""
    curve: dict[int, float]


def power_answers(
    results: StudyResults, measure: str = "intervention_ratio", *, target: float = 0.8, max_n: int = 200
) -> Iterator[PowerAnswer]:
    """For every pair of conditions: how many participants give ``target`` power on ``measure``."""
    names = results.conditions
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            xa, xb = paired(results.rows, measure, a, b)
            if len(xa) < 2:
                continue
            needed, curve = power(list(xa - xb), target=target, max_n=max_n)
            yield PowerAnswer(measure, a, b, needed, curve)
