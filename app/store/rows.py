"""Rows and records: a stored step is the engine's record, a stored session its spec and counters.

The prepared statements of the decision path and the translations between a database row and
what the store hands out live here, once; :mod:`app.store.repository` only runs them.
"""

from __future__ import annotations

from datetime import UTC, datetime
from enum import Enum
from typing import Any, cast

from sqlalchemy import Table, bindparam, case, func, insert, select, update
from sqlalchemy.engine import RowMapping

from app.domain import (
    N_ACTIONS,
    Action,
    DecisionKind,
    Notice,
    NoticeKind,
    ObservedBy,
    RobotStatus,
    SessionSpec,
    Status,
    StepInput,
)
from app.engine import StepRecord
from app.store.errors import StoreError
from app.store.models import CheckpointModel, ObservationModel, SessionModel, StepModel
from app.store.prepared import Prepared
from app.store.records import Observation, Pending, PendingLike, SessionInfo

SESSIONS = cast(Table, SessionModel.__table__)
STEPS = cast(Table, StepModel.__table__)
CHECKPOINTS = cast(Table, CheckpointModel.__table__)
OBSERVATIONS = cast(Table, ObservationModel.__table__)

#: The step columns that hold the record's fields one to one (the rest are derived below).
STATE_COLUMNS = ("performance", "engagement", "motivation")
SCORE_COLUMNS = tuple(f"score_{a.label}" for a in Action)

# Built once: the hot path (one decision) then only binds parameters to cached statements.
GET_SESSION = select(SESSIONS).where(SESSIONS.c.id == bindparam("sid"))
INSERT_STEP = insert(STEPS)
# The counters move on and the pending proposal is replaced (by the next one, or by nothing).
ADVANCE = (
    update(SESSIONS)
    .where(SESSIONS.c.id == bindparam("sid"))
    .values(
        step_count=SESSIONS.c.step_count + bindparam("n_steps"),
        interventions=SESSIONS.c.interventions + bindparam("n_interventions"),
        pending_proposal_id=bindparam("p_id"),
        pending_step=bindparam("p_step"),
        pending_proposed_at=bindparam("p_at", type_=SESSIONS.c.pending_proposed_at.type),
        pending_deadline=bindparam("p_deadline", type_=SESSIONS.c.pending_deadline.type),
    )
)
# The same, only from the step the writer knows the session is at, and not on an ended session:
# the decision path's append needs no read of the session first (0 rows: it was not there).
ADVANCE_FROM = Prepared(
    ADVANCE.where(SESSIONS.c.step_count == bindparam("at")).where(SESSIONS.c.status != Status.ENDED.value)
)
#: One step's row, as a decision writes it (``INSERT_STEP`` serves the batches).
INSERT_ONE_STEP = Prepared(INSERT_STEP)


def tallied_steps(session_id: str) -> Any:
    """The session's steps with the running counts a record carries (SQL window sums)."""
    return tallied_steps_of([session_id])


def tallied_steps_of(session_ids: Any) -> Any:
    """Steps of several sessions with the running counts a record carries (window sums per session)."""

    def running_count(condition: Any, label: str) -> Any:
        total = func.sum(case((condition, 1), else_=0))
        return total.over(partition_by=STEPS.c.session_id, order_by=STEPS.c.step).label(label)

    tallies = [running_count(STEPS.c.intervened, "t_interventions")]
    tallies += [running_count(STEPS.c.proposed_action == int(a), f"t_{a.label}") for a in Action]
    return select(STEPS, *tallies).where(STEPS.c.session_id.in_(list(session_ids))).subquery()


# -- rows and records -----------------------------------------------------------------------------


def _action(value: Any) -> Action | None:
    return None if value is None else Action(int(value))


def record_of(row: RowMapping) -> StepRecord:
    """A step row (of :func:`tallied_steps`) as the engine's record."""
    return StepRecord(
        step=int(row["step"]),
        state=(row["performance"], row["engagement"], row["motivation"]),
        proposed_action=Action(int(row["proposed_action"])),
        scores=tuple(row[c] for c in SCORE_COLUMNS),
        confidence=row["confidence"],
        decision=DecisionKind(row["decision"]),
        supervisor_action=_action(row["supervisor_action"]),
        executed_action=Action(int(row["executed_action"])),
        intervened=bool(row["intervened"]),
        state_after=(row["performance_after"], row["engagement_after"], row["motivation_after"]),
        reward=row["reward"],
        response_time_ms=row["response_time_ms"],
        interventions=int(row["t_interventions"]),
        proposed_counts=tuple(int(row[f"t_{a.label}"]) for a in Action),
        proposal_id=row["proposal_id"],
        proposed_at=row["proposed_at"],
        deadline=row["deadline"],
        decided_at=row["decided_at"],
        decided_by=row["decided_by"],
        window_s=row["window_s"],
        requires_confirmation=bool(row["requires_confirmation"]),
        excluded=bool(row["excluded"]),
        exclusion_reason=row["exclusion_reason"],
        excluded_at=row["excluded_at"],
        excluded_before_step=row["excluded_before_step"],
        input=None if row["input"] is None else StepInput(row["input"]),
        watched=None if row["watched"] is None else bool(row["watched"]),
        state_source=None if row["state_source"] is None else ObservedBy(row["state_source"]),
        state_coder=row["state_coder"],
        robot_status=None if row["robot_status"] is None else RobotStatus(row["robot_status"]),
        robot_done_at=row["robot_done_at"],
    )


def observation_of(row: RowMapping) -> Observation:
    """An observation row as the store's record of it."""
    return Observation(
        at=row["at"],
        state=(row["performance"], row["engagement"], row["motivation"]),
        source=ObservedBy(row["source"]),
        coder=row["coder"],
    )


def step_values(session_id: str, r: StepRecord, expert: Action | None = None) -> dict[str, Any]:
    """A record as the values of its step row; ``expert``: the expert's choice on its state, as the
    sessions layer computed it (``app.sessions.coaching``; ``None``: not known, stored as NULL)."""
    if len(r.scores) != N_ACTIONS:
        raise StoreError(f"step {r.step}: expected {N_ACTIONS} scores, got {len(r.scores)}")
    values: dict[str, Any] = {
        "session_id": session_id,
        "step": r.step,
        "proposed_action": int(r.proposed_action),
        "confidence": float(r.confidence),
        "decision": DecisionKind(r.decision).value,
        "supervisor_action": None if r.supervisor_action is None else int(r.supervisor_action),
        "executed_action": int(r.executed_action),
        "intervened": bool(r.intervened),
        "reward": float(r.reward),
        "response_time_ms": None if r.response_time_ms is None else float(r.response_time_ms),
        "proposal_id": r.proposal_id,
        "proposed_at": aware(r.proposed_at, "proposed_at"),
        "deadline": aware(r.deadline, "deadline"),
        "decided_at": aware(r.decided_at, "decided_at"),
        "decided_by": r.decided_by,
        "window_s": None if r.window_s is None else float(r.window_s),
        "requires_confirmation": bool(r.requires_confirmation),
        "excluded": bool(r.excluded),
        "exclusion_reason": r.exclusion_reason,
        "excluded_at": aware(r.excluded_at, "excluded_at"),
        "excluded_before_step": r.excluded_before_step,
        "expert_action": None if expert is None else int(expert),
        "input": None if r.input is None else StepInput(r.input).value,
        "watched": r.watched,
        "state_source": None if r.state_source is None else ObservedBy(r.state_source).value,
        "state_coder": r.state_coder,
        "robot_status": None if r.robot_status is None else RobotStatus(r.robot_status).value,
        "robot_done_at": aware(r.robot_done_at, "robot_done_at"),
    }
    values.update({c: float(v) for c, v in zip(STATE_COLUMNS, r.state, strict=True)})
    values.update({f"{c}_after": float(v) for c, v in zip(STATE_COLUMNS, r.state_after, strict=True)})
    values.update({c: float(v) for c, v in zip(SCORE_COLUMNS, r.scores, strict=True)})
    return values


def session_of(row: RowMapping) -> SessionInfo:
    """A session row as the store's record of it."""
    spec = SessionSpec(**{name: row[name] for name in SPEC_COLUMNS})
    pending = None
    if row["pending_proposal_id"] is not None:
        pending = Pending(
            row["pending_proposal_id"],
            int(row["pending_step"]),
            row["pending_proposed_at"],
            row["pending_deadline"],
        )
    return SessionInfo(
        id=row["id"],
        spec=spec,
        status=Status(row["status"]),
        created_at=row["created_at"],
        ended_at=row["ended_at"],
        step_count=int(row["step_count"]),
        interventions=int(row["interventions"]),
        pending=pending,
        owner=row["owner"],
        observers=tuple(row["observers"] or ()),
        notice=notice_of(row["notice"]),
    )


def notice_of(value: dict[str, Any] | None) -> Notice | None:
    """A stored notice (``{"kind", "step", "message"}``), or ``None``."""
    if not value:
        return None
    return Notice(NoticeKind(value["kind"]), int(value["step"]), str(value["message"]))


def notice_value(notice: Notice | None) -> dict[str, Any] | None:
    """A notice as it is stored."""
    return (
        None
        if notice is None
        else {"kind": notice.kind.value, "step": notice.step, "message": notice.message}
    )


SPEC_COLUMNS = tuple(SessionSpec.__dataclass_fields__)


def pending_params(pending: PendingLike | None) -> dict[str, Any]:
    """The bound parameters that set (or, for ``None``, clear) the pending proposal."""
    if pending is None:
        return {"p_id": None, "p_step": None, "p_at": None, "p_deadline": None}
    return {
        "p_id": pending.proposal_id,
        "p_step": pending.step,
        "p_at": aware(pending.proposed_at, "proposed_at"),
        "p_deadline": aware(pending.deadline, "deadline"),
    }


def plain(value: Any) -> Any:
    """Enum members as their plain values (every driver binds a str; not every one a StrEnum)."""
    return value.value if isinstance(value, Enum) else value


def aware(value: datetime | None, name: str) -> Any:
    if value is None:
        return None
    if value.tzinfo is None:
        raise StoreError(f"{name} must be an aware datetime (UTC), got naive {value!r}")
    return value.astimezone(UTC)
