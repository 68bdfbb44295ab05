"""The export's codebook, declared once: every column, its type, unit, levels and meaning.

Session columns say how their value is read off the stored session (``of``); step columns are
the steps table's columns of the same name (actions are written as their names). The CSV/JSONL
writers, the Parquet schema and the Frictionless ``datapackage.json`` are all made from
:data:`COLUMNS`.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import pyarrow as pa

from app.domain import (
    ACTION_NAMES,
    Condition,
    CountdownPolicy,
    DecisionKind,
    DecisionQuality,
    LearnerName,
    ObservedBy,
    ProfileName,
    RobotStatus,
    StateSource,
    Status,
    StepInput,
    SupervisorKind,
)
from app.store import SessionInfo
from app.store.studies import StudySession

EXPORT_VERSION = "1"
MEDIA_TYPES = {
    "csv": "text/csv; charset=utf-8",
    "jsonl": "application/x-ndjson",
    "json": "application/json",
    "parquet": "application/vnd.apache.parquet",
}


@dataclass(frozen=True, slots=True)
class Column:
    """One exported column and what it means."""

    name: str
    type: str
    """Frictionless type: string, integer, number, boolean, datetime, object."""
    description: str
    unit: str | None = None
    levels: tuple[str, ...] | None = None
    of: Callable[[SessionInfo], Any] | None = None
    """How a session column's value is read off the stored session; ``None``: a step column."""
    of_study: Callable[[StudySession | None], Any] | None = None
    """How a study column's value is read off the session's place in a study (``None`` outside one)."""
    derived: bool = False
    """A step column computed at export from the stored ones (not a column of the steps table)."""


_UNIT = "fraction in [0, 1]"
_OUTPUT = "learner output"


def _session(name: str, type_: str, description: str, of: Callable[[SessionInfo], Any], **kw: Any) -> Column:
    return Column(name, type_, description, of=of, **kw)


def _study(name: str, type_: str, description: str, of: Callable[[StudySession], Any]) -> Column:
    """A study column: empty outside studies."""
    return Column(name, type_, description, of_study=lambda tie: None if tie is None else of(tie))


COLUMNS: tuple[Column, ...] = (
    _session("session_id", "string", "Id of the session (uuid4, hex).", lambda s: s.id),
    _session("session_name", "string", "Name given to the session.", lambda s: s.spec.name),
    _session(
        "profile",
        "string",
        "The child's profile: the paper's three children or custom thresholds.",
        lambda s: s.spec.profile.value,
        levels=ProfileName.values(),
    ),
    _session(
        "motivation_threshold",
        "number",
        "Motivation at or above which a proposition succeeds.",
        lambda s: s.spec.motivation_threshold,
        unit=_UNIT,
    ),
    _session(
        "engagement_threshold",
        "number",
        "Engagement at or above which a proposition succeeds.",
        lambda s: s.spec.engagement_threshold,
        unit=_UNIT,
    ),
    _session(
        "learner",
        "string",
        "The learner proposing actions.",
        lambda s: s.spec.learner.value,
        levels=LearnerName.values(),
    ),
    _session(
        "learner_config",
        "object",
        "Overrides of the learner's configuration (JSON object).",
        lambda s: json.dumps(s.spec.learner_config, sort_keys=True),
    ),
    _session("seed", "integer", "Seed of the child's reset and of the learner.", lambda s: s.spec.seed),
    _session(
        "countdown_s",
        "number",
        "Supervisor's window per proposal; empty: no countdown.",
        lambda s: s.spec.countdown_s,
        unit="s",
    ),
    _session(
        "condition",
        "string",
        "supervised: the supervisor's action runs; unsupervised/autonomous: the "
        "proposal runs (autonomous: the learner does not learn).",
        lambda s: s.spec.condition.value,
        levels=Condition.values(),
    ),
    _session(
        "supervisor_kind",
        "string",
        "Who decided: a person, a script or an API client.",
        lambda s: s.spec.supervisor_kind.value,
        levels=SupervisorKind.values(),
    ),
    _session(
        "pretrained",
        "string",
        "Model the learner started from (sparc retrain); empty: from scratch.",
        lambda s: s.spec.pretrained,
    ),
    _session(
        "session_owner",
        "string",
        "Username of who created the session; empty: a batch run or from before accounts.",
        lambda s: s.owner,
    ),
    _session(
        "countdown_policy",
        "string",
        "fixed: every window is countdown_s; scaled: it grows as the confidence falls.",
        lambda s: s.spec.countdown_policy.value,
        levels=CountdownPolicy.values(),
    ),
    _session(
        "countdown_min_s",
        "number",
        "Scaled policy: the window at confidence 1.",
        lambda s: s.spec.countdown_min_s,
        unit="s",
    ),
    _session(
        "countdown_max_s",
        "number",
        "Scaled policy: the window at confidence 0.",
        lambda s: s.spec.countdown_max_s,
        unit="s",
    ),
    _session(
        "confirm_below",
        "number",
        "Below this confidence a proposal waited for an explicit decision (0: never).",
        lambda s: s.spec.confirm_below,
        unit=_UNIT,
    ),
    _session(
        "guard",
        "object",
        "The attention guard's settings (JSON object; docs/supervision.md).",
        lambda s: json.dumps(s.spec.guard.as_dict(), sort_keys=True),
    ),
    _session("session_created_at", "datetime", "When the session was created (UTC).", lambda s: s.created_at),
    _session(
        "session_ended_at",
        "datetime",
        "When the session ended (UTC); empty if it has not.",
        lambda s: s.ended_at,
    ),
    _session(
        "session_status",
        "string",
        "The session's status at export time.",
        lambda s: s.status.value,
        levels=Status.values(),
    ),
    Column("step", "integer", "Index of the step in the session, from 0."),
    Column("performance", "number", "Child's performance before the step.", _UNIT),
    Column("engagement", "number", "Child's engagement before the step.", _UNIT),
    Column("motivation", "number", "Child's motivation before the step.", _UNIT),
    Column("proposed_action", "string", "The action the learner proposed.", levels=ACTION_NAMES),
    Column(
        "score_encouragement", "number", "Learner's output for encouragement (paper: in [-1, 1]).", _OUTPUT
    ),
    Column("score_waving", "number", "Learner's output for waving.", _OUTPUT),
    Column("score_proposition", "number", "Learner's output for proposition.", _OUTPUT),
    Column("confidence", "number", "Learner's confidence in its proposal.", _UNIT),
    Column(
        "decision",
        "string",
        "accepted: confirmed; overridden: another action ran; timed_out: no answer "
        "before the deadline, the proposal ran (passive acceptance); autonomous: nobody was asked.",
        levels=DecisionKind.values(),
    ),
    Column(
        "supervisor_action",
        "string",
        "What the supervisor chose (or would have); empty: no answer.",
        levels=ACTION_NAMES,
    ),
    Column("executed_action", "string", "The action that ran.", levels=ACTION_NAMES),
    Column(
        "intervened",
        "boolean",
        "Supervised: the executed action differs from the proposal. Otherwise: "
        "the supervisor disagreed with it.",
    ),
    Column("reward", "number", "Change in the child's performance over the step.", "performance change"),
    Column("response_time_ms", "number", "Supervisor's response time; empty if unknown or timed out.", "ms"),
    Column("proposal_id", "string", "Id of the proposal (live sessions); empty for batch runs."),
    Column("proposed_at", "datetime", "When the proposal was made (UTC); empty for batch runs."),
    Column("deadline", "datetime", "When the proposal would run without an answer (UTC); empty: none."),
    Column("decided_at", "datetime", "When the decision was taken (UTC); empty for batch runs."),
    Column(
        "decided_by", "string", "Username of who decided; empty: a time-out, a batch run or before accounts."
    ),
    Column(
        "window_s",
        "number",
        "The window the proposal was given; empty: none (it waited, or a batch run).",
        "s",
    ),
    Column(
        "requires_confirmation",
        "boolean",
        "The proposal could not run by itself: it waited for an accept or an override.",
    ),
    Column(
        "excluded",
        "boolean",
        "The supervisor took back what the learner learnt from this step (the action still ran).",
    ),
    Column("exclusion_reason", "string", "Why the step was excluded; empty if it was not."),
    Column("excluded_at", "datetime", "When the step was excluded (UTC); empty if it was not."),
    Column(
        "excluded_before_step",
        "integer",
        "The step that was pending when this one was excluded (the learner forgot it just before "
        "learning from that step); empty if it was not excluded.",
    ),
    Column("performance_after", "number", "Child's performance after the step.", _UNIT),
    Column("engagement_after", "number", "Child's engagement after the step.", _UNIT),
    Column("motivation_after", "number", "Child's motivation after the step.", _UNIT),
    Column(
        "input",
        "string",
        "How the decision reached the server: key or pointer (the live page), api (a script), timer "
        "(nobody answered; the countdown ran out); empty: a batch run or a step stored before it was kept.",
        levels=StepInput.values(),
    ),
    Column(
        "watched",
        "boolean",
        "A page of the session was open and visible when the step was decided; empty: no page of "
        "the session had been open (an API-driven session), a batch run, or a step stored before.",
    ),
    Column(
        "state_source",
        "string",
        "Who or what gave the state before the step: simulated (the simulated child), observer (a "
        "person on the observer page), api or mqtt (a sensor); empty: a batch run or an older step.",
        levels=ObservedBy.values(),
    ),
    Column("state_coder", "string", "Who coded the state: the observer's username or the sensor's name."),
    Column(
        "robot_status",
        "string",
        "How the robot (or the operator) answered the action: done, failed, timeout (no answer in time; "
        "the session paused) or stopped (the emergency stop); empty: no robot, or no answer yet.",
        levels=RobotStatus.values(),
    ),
    Column("robot_done_at", "datetime", "When the robot's answer came (UTC); empty: no answer."),
    _session(
        "source",
        "string",
        "Where the child's state came from: simulated (the simulated child) or observed (a real child, "
        "coded by people and sensors; docs/robots.md).",
        lambda s: s.spec.source.value,
        levels=StateSource.values(),
    ),
    _session(
        "settle_s",
        "number",
        "Observed child: the longest wait for a fresh observation after the action was done.",
        lambda s: s.spec.settle_s,
        unit="s",
    ),
    _session(
        "robot",
        "object",
        "Where the action went (JSON object: kind simulated, mqtt or operator; broker, prefix and "
        "robot_timeout_s).",
        lambda s: json.dumps(s.spec.robot.as_dict(), sort_keys=True),
    ),
    _session(
        "coach",
        "boolean",
        "Coach mode: the live page said after each step what the expert would have done (docs/coaching.md).",
        lambda s: s.spec.coach,
    ),
    _study(
        "study_id",
        "string",
        "Id of the study the session is part of; empty outside studies.",
        lambda t: t.study_id,
    ),
    _study(
        "participant",
        "string",
        "The study participant's code (P01, …); empty outside studies.",
        lambda t: t.code,
    ),
    _study(
        "study_condition",
        "string",
        "The study's condition of the session (practice: the practice); empty outside studies.",
        lambda t: t.condition,
    ),
    _study(
        "position",
        "integer",
        "Where the session came in the participant's order (0: the practice, 1: first); empty outside one.",
        lambda t: t.position,
    ),
    Column(
        "expert_action",
        "string",
        "What the expert would have done on the state shown: the simulated child's own rule "
        "(its thresholds); empty for an observed child: a real child has no such rule.",
        levels=ACTION_NAMES,
    ),
    Column(
        "decision_quality",
        "string",
        "right: what ran was the expert's choice; accepted_wrong: a wrong proposal ran (accepted "
        "or let run); overrode_right: a right proposal was overridden; chose_wrong: a wrong "
        "proposal was overridden with another wrong action; empty for an observed child (no expert).",
        levels=DecisionQuality.values(),
        derived=True,
    ),
)
COLUMN_NAMES: tuple[str, ...] = tuple(c.name for c in COLUMNS)
SESSION_COLUMNS: tuple[Column, ...] = tuple(c for c in COLUMNS if c.of is not None)
STUDY_COLUMNS: tuple[Column, ...] = tuple(c for c in COLUMNS if c.of_study is not None)
STEP_COLUMNS: tuple[Column, ...] = tuple(c for c in COLUMNS if c.of is None and c.of_study is None)

_ARROW_TYPES = {
    "string": pa.string(),
    "object": pa.string(),
    "integer": pa.int64(),
    "number": pa.float64(),
    "boolean": pa.bool_(),
    "datetime": pa.timestamp("us", tz="UTC"),
}


def arrow_schema(metadata: dict[str, str] | None = None) -> pa.Schema:
    """The export's Arrow schema; each field carries its description and unit."""
    fields = []
    for c in COLUMNS:
        meta = {"description": c.description}
        if c.unit:
            meta["unit"] = c.unit
        if c.levels:
            meta["levels"] = json.dumps(list(c.levels))
        fields.append(pa.field(c.name, _ARROW_TYPES[c.type], nullable=True, metadata=meta))
    return pa.schema(fields, metadata=metadata)


def datapackage(path: str, fmt: str, *, sessions: Sequence[SessionInfo], rows: int) -> dict[str, Any]:
    """The Frictionless Data Package describing an export file."""
    fields = []
    for c in COLUMNS:
        field: dict[str, Any] = {"name": c.name, "type": c.type, "description": c.description}
        if c.type == "datetime":
            field["format"] = "default"  # ISO 8601, UTC ("Z")
        if c.unit:
            field["unit"] = c.unit
        if c.levels:
            field["constraints"] = {"enum": list(c.levels)}
            field["categories"] = list(c.levels)
        fields.append(field)
    resource: dict[str, Any] = {
        "name": "steps",
        "path": path,
        "format": fmt,
        "mediatype": MEDIA_TYPES[fmt].split(";")[0],
        "encoding": "utf-8",
        "profile": "tabular-data-resource" if fmt == "csv" else "data-resource",
        "description": "One row per executed step of a SPARC Studio session; the session's settings repeat "
        "on every row.",
        "schema": {"fields": fields, "primaryKey": ["session_id", "step"], "missingValues": [""]},
        "sparc": {"sessions": [s.id for s in sessions], "rows": rows},
    }
    if fmt == "csv":
        resource["dialect"] = {"delimiter": ",", "header": True, "quoteChar": '"'}
    return {
        "profile": "tabular-data-package",
        "name": "sparc-studio-steps",
        "title": "SPARC Studio: supervised decisions, one row per step",
        "created": datetime.now(UTC).isoformat().replace("+00:00", "Z"),
        "sparc_export_version": EXPORT_VERSION,
        "resources": [resource],
    }
