"""A study's results: rows from the decision logs, the summary, the comparisons, the export.

One row per participant × condition (``analysis.ResultRow``), made the same way from a stored
study (:func:`study_results`) and from a simulated one (``app.studies.simulate``):

- ``intervention_ratio``: interventions ÷ steps (in ``wizard`` every step is one);
- ``agreement``: the share of steps whose executed action is the expert rule's (the child's own
  rule, ``app.sessions.coaching.expert_action``: known in simulation only);
- ``final_performance``: the child's performance after the last step;
- ``median_response_ms``: the median response time of the steps someone answered;
- ``time_to_finish_s``: from the session's start to its end (simulated: the sum of the response
  times and the time-outs' windows);
- the raw TLX and its six subscales, when the questionnaire was answered.

The export is a table of those rows plus the participant's order, described by :data:`COLUMNS`
(the codebook: CSV and Parquet are made from it, and so is the ``datapackage.json``).
"""

from __future__ import annotations

import itertools
import statistics
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from typing import Any

import pyarrow as pa

from app.domain import TLX_MAX, TLX_MIN, TLX_SCALES, DecisionKind, SessionSpec, Status
from app.engine import StepRecord
from app.sessions.attended import LeftOut, left_out_words, persons_steps
from app.sessions.coaching import expert_action
from app.sessions.export import to_bytes
from app.store import Store
from app.studies.analysis import MEASURES, Comparison, ResultRow, compare, raw_tlx, summary
from app.studies.design import StudyDesign, from_dict

#: The measures compared between every pair of conditions (the study's main measures).
MAIN_MEASURES = ("intervention_ratio", "agreement", "final_performance", "tlx")
RESULT_FORMATS = ("json", "csv", "parquet")
#: A TLX column's range, as the codebook says it.
TLX_RANGE = f"{TLX_MIN}-{TLX_MAX}"


def result_row(
    participant: str,
    condition: str,
    position: int,
    spec: SessionSpec,
    records: Sequence[StepRecord],
    *,
    time_to_finish_s: float | None,
    scales: dict[str, int] | None = None,
    session_id: str | None = None,
    set_at: dict[str, str] | None = None,
    left_out: int = 0,
) -> ResultRow:
    """The row of one participant in one condition, from the session's settings and log."""
    steps = len(records)
    interventions = sum(r.intervened for r in records)
    agree = sum(r.executed_action == expert_action(r.state, spec) for r in records)
    times = [
        r.response_time_ms
        for r in records
        if r.response_time_ms is not None and r.decision is not DecisionKind.TIMED_OUT
    ]
    return ResultRow(
        participant=participant,
        condition=condition,
        position=position,
        steps=steps,
        interventions=interventions,
        intervention_ratio=interventions / steps if steps else float("nan"),
        agreement=agree / steps if steps else float("nan"),
        final_performance=float(records[-1].state_after[0]) if records else float("nan"),
        median_response_ms=float(statistics.median(times)) if times else None,
        time_to_finish_s=time_to_finish_s,
        tlx=None if scales is None else raw_tlx({k: float(v) for k, v in scales.items()}),
        tlx_scales={k: float(v) for k, v in (scales or {}).items()},
        session_id=session_id,
        tlx_set_at=set_at,
        steps_left_out=left_out,
    )


def simulated_time_s(records: Sequence[StepRecord]) -> float:
    """A headless session's time: each answer's response time, each time-out's window (``window_s``)."""
    total = 0.0
    for r in records:
        if r.decision is DecisionKind.TIMED_OUT or r.response_time_ms is None:
            total += r.window_s or 0.0
        else:
            total += r.response_time_ms / 1000
    return total


@dataclass(frozen=True, slots=True)
class StudyResults:
    """Everything the results page, the API and the export show."""

    design: StudyDesign
    rows: list[ResultRow]
    orders: dict[str, tuple[str, ...]]
    """Each participant's order of conditions, as assigned."""
    left_out: tuple[LeftOut, ...] = ()
    """The steps no row counts, by reason (their numbers are per session: only the counts add)."""

    @property
    def left_out_sentence(self) -> str:
        """What the rows leave out, in one sentence (empty when nothing)."""
        return left_out_words(self.left_out)

    @property
    def conditions(self) -> list[str]:
        return [c.name for c in self.design.conditions]

    def summary(self) -> dict[str, dict[str, dict[str, float]]]:
        return summary(self.rows, self.conditions)

    def comparisons(self) -> list[Comparison]:
        """Every main measure between every pair of conditions (in the study's order)."""
        pairs = itertools.combinations(self.conditions, 2)
        return [compare(self.rows, m, a, b) for a, b in pairs for m in MAIN_MEASURES]

    def as_json(self) -> dict[str, Any]:
        """The results as plain JSON values (NaN as null)."""
        rows = [{**r.as_dict(), "order": list(self.orders.get(r.participant, ()))} for r in self.rows]
        for r, row in zip(self.rows, rows, strict=True):
            row["tlx_scales"] = dict(r.tlx_scales) or None
        return _finite(
            {
                "study": self.design.name,
                "conditions": self.conditions,
                "rows": rows,
                "summary": self.summary(),
                "comparisons": [asdict(c) for c in self.comparisons()],
                "left_out": self.left_out_sentence,
            }
        )


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if value == value and abs(value) != float("inf") else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def study_results(store: Store, study_id: str) -> StudyResults:
    """The results of a stored study, from its participants' sessions and questionnaires (a
    withdrawn participant's left out; their data stays stored)."""
    study = store.studies.study(study_id)
    design = from_dict(study.design)
    answers = store.studies.questionnaires(study_id)
    participants = store.studies.participants(study_id)
    withdrawn = {p.code for p in participants if p.withdrawn_at is not None}
    rows: list[ResultRow] = []
    left_out: list[LeftOut] = []
    for tie in store.studies.sessions(study_id):
        if tie.position == 0 or tie.code in withdrawn:  # the practice is not a condition
            continue
        info = store.get_session(tie.session_id)
        if info.status is not Status.ENDED:  # a session under way is not a result yet
            continue
        ended = info.ended_at
        elapsed = None if ended is None else (ended - info.created_at).total_seconds()
        answer = answers.get(tie.session_id)
        # Only what the person decided or let run while watching (app/sessions/attended.py).
        records, left = persons_steps(store.steps(tie.session_id))
        left_out.extend(left)
        scales = None if answer is None else answer.scales
        rows.append(
            result_row(
                tie.code,
                tie.condition,
                tie.position,
                info.spec,
                records,
                time_to_finish_s=elapsed,
                scales=scales,
                session_id=tie.session_id,
                set_at=None if answer is None else answer.set_at,
                left_out=sum(len(item.steps) for item in left),
            )
        )
    orders = {p.code: p.order for p in participants if p.code not in withdrawn}
    reasons: dict[str, list[int]] = {}
    for item in left_out:
        reasons.setdefault(item.reason, []).extend(item.steps)
    totals = tuple(LeftOut(reason, tuple(steps)) for reason, steps in reasons.items())
    return StudyResults(design, sorted(rows, key=lambda r: (r.participant, r.position)), orders, totals)


# -- the export and its codebook ----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ResultColumn:
    name: str
    type: str
    """Frictionless type: string, integer or number."""
    description: str
    unit: str | None = None


COLUMNS: tuple[ResultColumn, ...] = (
    ResultColumn("participant", "string", "the participant's code (P01, P02, …)"),
    ResultColumn("condition", "string", "the condition (a session template of the study)"),
    ResultColumn("position", "integer", "where the condition came in the participant's order (1: first)"),
    ResultColumn(
        "session_id",
        "string",
        "the session the row is made from: the step export's session_id (empty: simulated)",
    ),
    ResultColumn("order", "string", "the participant's order of conditions, as assigned (names joined by >)"),
    ResultColumn("steps", "integer", "steps run", "steps"),
    ResultColumn("interventions", "integer", "steps where the supervisor's action ran instead of a proposal"),
    ResultColumn("intervention_ratio", "number", MEASURES["intervention_ratio"], "fraction in [0, 1]"),
    ResultColumn("agreement", "number", MEASURES["agreement"] + " (known in simulation only)", "fraction"),
    ResultColumn("final_performance", "number", MEASURES["final_performance"], "fraction in [0, 1]"),
    ResultColumn("median_response_ms", "number", MEASURES["median_response_ms"], "ms"),
    ResultColumn("time_to_finish_s", "number", MEASURES["time_to_finish_s"], "s"),
    ResultColumn(
        "tlx", "number", "raw NASA-TLX: the mean of the six subscales (empty: not answered)", TLX_RANGE
    ),
    *(ResultColumn(f"tlx_{s}", "number", f"NASA-TLX subscale: {s}", TLX_RANGE) for s in TLX_SCALES),
    ResultColumn(
        "steps_left_out",
        "integer",
        "steps of the session this row does not count: their countdown ran out while no page of the "
        "session was open and visible, so nobody decided them",
        "steps",
    ),
)
_ARROW = {"string": pa.string(), "integer": pa.int64(), "number": pa.float64()}


def results_table(results: StudyResults) -> pa.Table:
    """The export's table: one row per participant × condition, typed by the codebook."""
    rows = [{**r.as_dict(), "order": ">".join(results.orders.get(r.participant, ()))} for r in results.rows]
    schema = pa.schema(
        [
            pa.field(c.name, _ARROW[c.type], nullable=True, metadata={"description": c.description})
            for c in COLUMNS
        ]
    )
    data = {c.name: [_finite(row.get(c.name)) for row in rows] for c in COLUMNS}
    return pa.Table.from_pydict(data, schema=schema)


def results_bytes(results: StudyResults, fmt: str) -> bytes:
    """The results as CSV or Parquet (``json``: :meth:`StudyResults.as_json`)."""
    if fmt not in ("csv", "parquet"):
        raise ValueError(f"unknown results format {fmt!r}: expected one of {', '.join(RESULT_FORMATS)}")
    return to_bytes(results_table(results), fmt)


def datapackage(results: StudyResults, path: str, fmt: str) -> dict[str, Any]:
    """The Frictionless Data Package describing a results file."""
    fields = []
    for c in COLUMNS:
        field: dict[str, Any] = {"name": c.name, "type": c.type, "description": c.description}
        if c.unit:
            field["unit"] = c.unit
        if c.name == "condition":
            field["constraints"] = {"enum": results.conditions}
        fields.append(field)
    resource: dict[str, Any] = {
        "name": "results",
        "path": path,
        "format": fmt,
        "profile": "tabular-data-resource" if fmt == "csv" else "data-resource",
        "description": f"The study {results.design.name!r}: one row per participant × condition.",
        "schema": {"fields": fields, "primaryKey": ["participant", "condition"], "missingValues": [""]},
    }
    return {
        "profile": "tabular-data-package",
        "name": "sparc-studio-study-results",
        "title": f"SPARC Studio study results: {results.design.name}",
        "created": datetime.now(UTC).isoformat().replace("+00:00", "Z"),
        "resources": [resource],
    }
