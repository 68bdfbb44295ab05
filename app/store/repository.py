"""The one writer: sessions and their decision logs, one durable transaction per decision.

:class:`Store` is what the CLI, the live sessions and the web layer call. Every method is
thread-safe: writes are serialised by a lock (one writer, as SQLite wants; on PostgreSQL it
keeps the step order per session simple), reads run concurrently.

Steps are group-committed: the steps that threads hand to :meth:`Store.append_step` while
another commit is under way wait for the writer lock together and are then committed in one
transaction, one fsync for all of them. Each call still returns only after its step is durable,
and a step refused by its checks (or failing its writes) fails alone.
"""

from __future__ import annotations

import contextlib
import threading
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from typing import Any, Literal, cast

from sqlalchemy import Select, Table, bindparam, insert, select, update
from sqlalchemy.engine import Connection, RowMapping

from app.domain import CONDITIONS, N_ACTIONS
from app.engine import StepRecord
from app.sim.child import PROFILES
from app.store.database import Database, translate_errors
from app.store.errors import InvalidSpec, SessionNotFound, StoreError
from app.store.models import STATUSES, SUPERVISOR_KINDS, CheckpointModel, SessionModel, StepModel

Status = Literal["running", "paused", "ended"]
SupervisorKind = Literal["person", "script", "api"]

_SESSIONS = cast(Table, SessionModel.__table__)
_STEPS = cast(Table, StepModel.__table__)
_CHECKPOINTS = cast(Table, CheckpointModel.__table__)

# Built once: the hot path (one decision) then only binds parameters to cached statements.
_GET_SESSION = select(_SESSIONS).where(_SESSIONS.c.id == bindparam("sid"))
_INSERT_STEP = insert(_STEPS)
# The counters move on and the pending proposal is replaced (by the next one, or by nothing).
_ADVANCE = (
    update(_SESSIONS)
    .where(_SESSIONS.c.id == bindparam("sid"))
    .values(
        step_count=_SESSIONS.c.step_count + bindparam("n_steps"),
        interventions=_SESSIONS.c.interventions + bindparam("n_interventions"),
        pending_proposal_id=bindparam("p_id"),
        pending_step=bindparam("p_step"),
        pending_proposed_at=bindparam("p_at", type_=_SESSIONS.c.pending_proposed_at.type),
        pending_deadline=bindparam("p_deadline", type_=_SESSIONS.c.pending_deadline.type),
    )
)
_NO_PENDING: dict[str, Any] = {"p_id": None, "p_step": None, "p_at": None, "p_deadline": None}


def utcnow() -> datetime:
    """Now, as an aware UTC datetime."""
    return datetime.now(UTC)


def new_id() -> str:
    """A fresh id for a session or a proposal (uuid4, hex)."""
    return uuid.uuid4().hex


# -- values -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SessionSpec:
    """A session's settings: everything needed to rebuild its child and learner from scratch."""

    name: str
    profile: str = "high"
    """``high``, ``asymmetric``, ``low`` (the paper's children) or ``custom``."""
    motivation_threshold: float | None = None
    """The child's thresholds; ``None`` takes the named profile's."""
    engagement_threshold: float | None = None
    learner: str = "sparc"
    learner_config: dict[str, Any] = field(default_factory=dict)
    """Overrides of the learner's config dataclass (JSON values)."""
    seed: int = 0
    """Seeds the child's reset and the learner."""
    countdown_s: float | None = 3.0
    """The supervisor's window per proposal; ``None``: wait for an explicit decision."""
    condition: str = "supervised"
    supervisor_kind: str = "person"
    """Who decides: a ``person`` on the page, a ``script`` (CLI, simulation) or an ``api`` client."""
    pretrained: str | None = None
    """Path of a model saved by ``sparc retrain`` that the learner starts from."""

    def __post_init__(self) -> None:
        # Fill the thresholds of a named profile, so that a stored spec is always complete.
        if self.profile in PROFILES:
            named = PROFILES[self.profile]
            if self.motivation_threshold is None:
                object.__setattr__(self, "motivation_threshold", named.motivation_threshold)
            if self.engagement_threshold is None:
                object.__setattr__(self, "engagement_threshold", named.engagement_threshold)

    def validate(self) -> None:
        """Raise :class:`InvalidSpec` naming the first bad setting."""
        from app.learner import LEARNERS

        if not isinstance(self.name, str) or not 0 < len(self.name.strip()) <= 200:
            raise InvalidSpec(f"name must be 1 to 200 characters, got {self.name!r}")
        if self.profile not in (*PROFILES, "custom"):
            raise InvalidSpec(
                f"unknown child profile {self.profile!r}: expected one of {', '.join((*PROFILES, 'custom'))}"
            )
        for name in ("motivation_threshold", "engagement_threshold"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
                raise InvalidSpec(f"{name} must be a number in [0, 1], got {value!r}")
        if self.learner not in LEARNERS:
            raise InvalidSpec(f"unknown learner {self.learner!r}: expected one of {', '.join(LEARNERS)}")
        if not isinstance(self.learner_config, dict):
            raise InvalidSpec(f"learner_config must be a dict, got {type(self.learner_config).__name__}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**63:
            raise InvalidSpec(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.countdown_s is not None and (
            isinstance(self.countdown_s, bool)
            or not isinstance(self.countdown_s, int | float)
            or not self.countdown_s > 0
        ):
            raise InvalidSpec(
                f"countdown_s must be a positive number of seconds or None, got {self.countdown_s!r}"
            )
        if self.condition not in CONDITIONS:
            raise InvalidSpec(
                f"unknown condition {self.condition!r}: expected one of {', '.join(CONDITIONS)}"
            )
        if self.supervisor_kind not in SUPERVISOR_KINDS:
            raise InvalidSpec(
                f"unknown supervisor kind {self.supervisor_kind!r}: "
                f"expected one of {', '.join(SUPERVISOR_KINDS)}"
            )

    def as_dict(self) -> dict[str, Any]:
        """The settings as a plain dict (JSON-ready)."""
        return {
            "name": self.name,
            "profile": self.profile,
            "motivation_threshold": self.motivation_threshold,
            "engagement_threshold": self.engagement_threshold,
            "learner": self.learner,
            "learner_config": dict(self.learner_config),
            "seed": self.seed,
            "countdown_s": self.countdown_s,
            "condition": self.condition,
            "supervisor_kind": self.supervisor_kind,
            "pretrained": self.pretrained,
        }


@dataclass(frozen=True, slots=True)
class Pending:
    """A proposal awaiting a decision, as the session row keeps it (id, step, absolute times)."""

    proposal_id: str
    step: int
    proposed_at: datetime
    deadline: datetime | None
    """``None``: no countdown (or paused)."""


@dataclass(frozen=True, slots=True)
class SessionInfo:
    """A snapshot of a stored session."""

    id: str
    spec: SessionSpec
    status: Status
    created_at: datetime
    ended_at: datetime | None
    step_count: int
    """Steps executed (and stored) so far; the next step's index."""
    interventions: int
    pending_proposal_id: str | None = None
    pending_step: int | None = None
    pending_proposed_at: datetime | None = None
    pending_deadline: datetime | None = None

    @property
    def name(self) -> str:
        """The session's name."""
        return self.spec.name


@dataclass(frozen=True, slots=True)
class StepRow:
    """One stored step: the :class:`~app.engine.StepRecord` plus its session and its times."""

    session_id: str
    step: int
    performance: float
    engagement: float
    motivation: float
    proposed_action: int
    scores: tuple[float, ...]
    confidence: float
    decision: str
    supervisor_action: int | None
    executed_action: int
    intervened: bool
    reward: float
    response_time_ms: float | None
    proposal_id: str | None
    proposed_at: datetime | None
    deadline: datetime | None
    decided_at: datetime | None
    performance_after: float
    engagement_after: float
    motivation_after: float

    @property
    def state(self) -> tuple[float, float, float]:
        """The state the proposal was made on."""
        return (self.performance, self.engagement, self.motivation)

    @property
    def state_after(self) -> tuple[float, float, float]:
        """The state after the executed action."""
        return (self.performance_after, self.engagement_after, self.motivation_after)

    def to_record(self) -> StepRecord:
        """The engine's record, for replay."""
        return StepRecord(
            step=self.step,
            state=self.state,
            proposed_action=self.proposed_action,
            scores=self.scores,
            confidence=self.confidence,
            decision=self.decision,  # type: ignore[arg-type]
            supervisor_action=self.supervisor_action,
            executed_action=self.executed_action,
            intervened=self.intervened,
            state_after=self.state_after,
            reward=self.reward,
            response_time_ms=self.response_time_ms,
        )


# -- conversions ------------------------------------------------------------------------------


def _session_info(row: RowMapping) -> SessionInfo:
    spec = SessionSpec(
        name=row["name"],
        profile=row["profile"],
        motivation_threshold=row["motivation_threshold"],
        engagement_threshold=row["engagement_threshold"],
        learner=row["learner"],
        learner_config=dict(row["learner_config"] or {}),
        seed=int(row["seed"]),
        countdown_s=row["countdown_s"],
        condition=row["condition"],
        supervisor_kind=row["supervisor_kind"],
        pretrained=row["pretrained"],
    )
    return SessionInfo(
        id=row["id"],
        spec=spec,
        status=row["status"],
        created_at=row["created_at"],
        ended_at=row["ended_at"],
        step_count=int(row["step_count"]),
        interventions=int(row["interventions"]),
        pending_proposal_id=row["pending_proposal_id"],
        pending_step=row["pending_step"],
        pending_proposed_at=row["pending_proposed_at"],
        pending_deadline=row["pending_deadline"],
    )


def _step_row(row: RowMapping) -> StepRow:
    return StepRow(
        session_id=row["session_id"],
        step=int(row["step"]),
        performance=row["performance"],
        engagement=row["engagement"],
        motivation=row["motivation"],
        proposed_action=int(row["proposed_action"]),
        scores=(row["score_encouragement"], row["score_waving"], row["score_proposition"]),
        confidence=row["confidence"],
        decision=row["decision"],
        supervisor_action=None if row["supervisor_action"] is None else int(row["supervisor_action"]),
        executed_action=int(row["executed_action"]),
        intervened=bool(row["intervened"]),
        reward=row["reward"],
        response_time_ms=row["response_time_ms"],
        proposal_id=row["proposal_id"],
        proposed_at=row["proposed_at"],
        deadline=row["deadline"],
        decided_at=row["decided_at"],
        performance_after=row["performance_after"],
        engagement_after=row["engagement_after"],
        motivation_after=row["motivation_after"],
    )


def _step_values(
    session_id: str,
    record: StepRecord,
    *,
    proposal_id: str | None,
    proposed_at: datetime | None,
    deadline: datetime | None,
    decided_at: datetime | None,
) -> dict[str, Any]:
    if len(record.scores) != N_ACTIONS:
        raise StoreError(f"step {record.step}: expected {N_ACTIONS} scores, got {len(record.scores)}")
    return {
        "session_id": session_id,
        "step": record.step,
        "performance": float(record.state[0]),
        "engagement": float(record.state[1]),
        "motivation": float(record.state[2]),
        "proposed_action": int(record.proposed_action),
        "score_encouragement": float(record.scores[0]),
        "score_waving": float(record.scores[1]),
        "score_proposition": float(record.scores[2]),
        "confidence": float(record.confidence),
        "decision": record.decision,
        "supervisor_action": None if record.supervisor_action is None else int(record.supervisor_action),
        "executed_action": int(record.executed_action),
        "intervened": bool(record.intervened),
        "reward": float(record.reward),
        "response_time_ms": None if record.response_time_ms is None else float(record.response_time_ms),
        "proposal_id": proposal_id,
        "proposed_at": proposed_at,
        "deadline": deadline,
        "decided_at": decided_at,
        "performance_after": float(record.state_after[0]),
        "engagement_after": float(record.state_after[1]),
        "motivation_after": float(record.state_after[2]),
    }


_CLEAR_PENDING = {
    "pending_proposal_id": None,
    "pending_step": None,
    "pending_proposed_at": None,
    "pending_deadline": None,
}


# -- the store --------------------------------------------------------------------------------


class _Job:
    """One caller's part of a group commit: checks (reads only), then writes."""

    __slots__ = ("check", "done", "error", "result", "what", "write")

    def __init__(
        self, check: Callable[[Connection], Any], write: Callable[[Connection, Any], Any], what: str
    ) -> None:
        self.check = check
        self.write = write
        self.what = what
        self.done = False
        self.result: Any = None
        self.error: BaseException | None = None


class Store:
    """Sessions and steps in one database; the only writer."""

    def __init__(self, db: Database) -> None:
        self.db = db
        self._lock = threading.RLock()
        # Steps waiting for the writer lock, committed together by whoever gets it (group commit).
        self._queue: list[_Job] = []
        self._queue_lock = threading.Lock()
        #: Transactions committed by group commits, and the steps they carried (for tests, benchmarks).
        self.group_commits = 0
        self.grouped_steps = 0

    # -- reads ---------------------------------------------------------------------------------

    def get_session(self, session_id: str) -> SessionInfo:
        """The session's snapshot; :class:`SessionNotFound` if there is none."""
        with translate_errors("reading a session"), self.db.engine.connect() as conn:
            return self._get(conn, session_id)

    def list_sessions(
        self,
        *,
        profile: str | Sequence[str] | None = None,
        learner: str | Sequence[str] | None = None,
        condition: str | Sequence[str] | None = None,
        since: datetime | None = None,
        until: datetime | None = None,
        status: str | Sequence[str] | None = None,
        ids: Sequence[str] | None = None,
    ) -> list[SessionInfo]:
        """Sessions, oldest first, filtered (each filter takes a value or several)."""
        query: Select[Any] = select(_SESSIONS)
        for column, wanted in (
            (_SESSIONS.c.profile, profile),
            (_SESSIONS.c.learner, learner),
            (_SESSIONS.c.condition, condition),
            (_SESSIONS.c.status, status),
            (_SESSIONS.c.id, ids),
        ):
            if wanted is not None:
                values = [wanted] if isinstance(wanted, str) else list(wanted)
                query = query.where(column.in_(values))
        if since is not None:
            query = query.where(_SESSIONS.c.created_at >= _aware(since, "since"))
        if until is not None:
            query = query.where(_SESSIONS.c.created_at < _aware(until, "until"))
        query = query.order_by(_SESSIONS.c.created_at, _SESSIONS.c.id)
        with translate_errors("listing sessions"), self.db.engine.connect() as conn:
            return [_session_info(row) for row in conn.execute(query).mappings()]

    def steps(self, session_id: str, *, start: int = 0) -> list[StepRow]:
        """The session's stored steps from ``start``, in order."""
        query = (
            select(_STEPS)
            .where(_STEPS.c.session_id == session_id, _STEPS.c.step >= start)
            .order_by(_STEPS.c.step)
        )
        with translate_errors("reading steps"), self.db.engine.connect() as conn:
            self._get(conn, session_id)
            return [_step_row(row) for row in conn.execute(query).mappings()]

    def step_records(self, session_id: str, *, start: int = 0) -> list[StepRecord]:
        """The session's decision log as engine records, for replay."""
        return [row.to_record() for row in self.steps(session_id, start=start)]

    # -- writes --------------------------------------------------------------------------------

    def create_session(
        self, spec: SessionSpec, *, session_id: str | None = None, created_at: datetime | None = None
    ) -> SessionInfo:
        """Store a new running session with no steps."""
        spec.validate()
        values = {
            "id": session_id or new_id(),
            **spec.as_dict(),
            "created_at": _aware(created_at, "created_at") if created_at else utcnow(),
            "ended_at": None,
            "status": "running",
            "step_count": 0,
            "interventions": 0,
            **_CLEAR_PENDING,
        }
        with self._write("creating a session") as conn:
            conn.execute(insert(_SESSIONS).values(**values))
            return self._get(conn, values["id"])

    def append_step(
        self,
        session_id: str,
        record: StepRecord,
        *,
        proposal_id: str | None = None,
        proposed_at: datetime | None = None,
        deadline: datetime | None = None,
        decided_at: datetime | None = None,
        next_pending: Pending | None = None,
    ) -> SessionInfo:
        """Durably store one executed step, update the counters, set the next pending proposal.

        One transaction: the step row, ``step_count`` and ``interventions``, and the pending
        proposal (``next_pending``, which must be for the following step; ``None`` clears it).
        """
        values = _step_values(
            session_id,
            record,
            proposal_id=proposal_id,
            proposed_at=_aware(proposed_at, "proposed_at"),
            deadline=_aware(deadline, "deadline"),
            decided_at=_aware(decided_at, "decided_at"),
        )
        pending: dict[str, Any] = _NO_PENDING
        if next_pending is not None:
            if next_pending.step != record.step + 1:
                raise StoreError(
                    f"the pending proposal after step {record.step} is for step {record.step + 1}, "
                    f"not step {next_pending.step}"
                )
            pending = {
                "p_id": next_pending.proposal_id,
                "p_step": next_pending.step,
                "p_at": _aware(next_pending.proposed_at, "proposed_at"),
                "p_deadline": _aware(next_pending.deadline, "deadline"),
            }
        intervened = int(bool(record.intervened))
        params = {"sid": session_id, "n_steps": 1, "n_interventions": intervened, **pending}

        def check(conn: Connection) -> SessionInfo:
            info = self._get(conn, session_id)
            self._check_next(info, record.step)
            return info

        def write(conn: Connection, info: SessionInfo) -> SessionInfo:
            conn.execute(_INSERT_STEP, values)
            conn.execute(_ADVANCE, params)
            # What the row now holds, without reading it back (this process is the only writer).
            return replace(
                info,
                step_count=info.step_count + 1,
                interventions=info.interventions + intervened,
                pending_proposal_id=pending["p_id"],
                pending_step=pending["p_step"],
                pending_proposed_at=pending["p_at"],
                pending_deadline=pending["p_deadline"],
            )

        result: SessionInfo = self._grouped(_Job(check, write, f"storing step {record.step}"))
        return result

    def append_steps(self, session_id: str, records: Iterable[StepRecord]) -> SessionInfo:
        """Store many steps in one transaction (batch runs such as ``sparc simulate --db``)."""
        records = list(records)
        with self._write(f"storing {len(records)} steps") as conn:
            info = self._get(conn, session_id)
            if not records:
                return info
            self._check_next(info, records[0].step)
            expected = records[0].step
            rows = []
            for record in records:
                if record.step != expected:
                    raise StoreError(
                        f"steps must be consecutive: expected step {expected}, got {record.step}"
                    )
                expected += 1
                rows.append(
                    _step_values(
                        session_id,
                        record,
                        proposal_id=None,
                        proposed_at=None,
                        deadline=None,
                        decided_at=None,
                    )
                )
            conn.execute(_INSERT_STEP, rows)
            n_interventions = sum(bool(r.intervened) for r in records)
            conn.execute(
                _ADVANCE,
                {
                    "sid": session_id,
                    "n_steps": len(records),
                    "n_interventions": n_interventions,
                    **_NO_PENDING,
                },
            )
            return self._get(conn, session_id)

    def set_pending(
        self,
        session_id: str,
        *,
        proposal_id: str,
        step: int,
        proposed_at: datetime,
        deadline: datetime | None,
    ) -> None:
        """Record the proposal awaiting a decision (its id and deadline survive a restart)."""
        with self._write("storing the pending proposal") as conn:
            info = self._get(conn, session_id)
            self._check_next(info, step)
            conn.execute(
                update(_SESSIONS)
                .where(_SESSIONS.c.id == session_id)
                .values(
                    pending_proposal_id=proposal_id,
                    pending_step=step,
                    pending_proposed_at=_aware(proposed_at, "proposed_at"),
                    pending_deadline=_aware(deadline, "deadline"),
                )
            )

    def set_status(self, session_id: str, status: str) -> SessionInfo:
        """Pause, resume or end a session; ending sets ``ended_at`` and is final."""
        if status not in STATUSES:
            raise StoreError(f"unknown status {status!r}: expected one of {', '.join(STATUSES)}")
        with self._write(f"setting the status to {status}") as conn:
            info = self._get(conn, session_id)
            if info.status == "ended" and status != "ended":
                raise StoreError(f"session {session_id} has ended; it cannot be {status} again")
            values: dict[str, Any] = {"status": status}
            if status == "ended" and info.ended_at is None:
                values["ended_at"] = utcnow()
                values.update(_CLEAR_PENDING)
            conn.execute(update(_SESSIONS).where(_SESSIONS.c.id == session_id).values(**values))
            return self._get(conn, session_id)

    def delete_session(self, session_id: str) -> None:
        """Remove a session with its steps and checkpoints."""
        with self._write("deleting a session") as conn:
            self._get(conn, session_id)
            for table in (_CHECKPOINTS, _STEPS):
                conn.execute(table.delete().where(table.c.session_id == session_id))
            conn.execute(_SESSIONS.delete().where(_SESSIONS.c.id == session_id))

    # -- checkpoints (a cache for resume) ------------------------------------------------------

    def save_checkpoint(self, session_id: str, step: int, payload: bytes) -> None:
        """Cache the serialised state after ``step`` steps (replaces one at the same step)."""
        with self._write("storing a checkpoint") as conn:
            info = self._get(conn, session_id)
            if not 0 <= step <= info.step_count:
                raise StoreError(
                    f"checkpoint at step {step}, but the session has {info.step_count} steps"
                )
            conn.execute(
                _CHECKPOINTS.delete().where(
                    _CHECKPOINTS.c.session_id == session_id, _CHECKPOINTS.c.step == step
                )
            )
            conn.execute(
                insert(_CHECKPOINTS).values(
                    session_id=session_id, step=step, created_at=utcnow(), payload=payload
                )
            )

    def checkpoints(self, session_id: str) -> list[int]:
        """The steps at which the session has a checkpoint, in order."""
        query = select(_CHECKPOINTS.c.step).where(_CHECKPOINTS.c.session_id == session_id)
        with translate_errors("reading checkpoints"), self.db.engine.connect() as conn:
            return sorted(int(s) for s in conn.execute(query).scalars())

    def load_checkpoint(self, session_id: str, step: int) -> bytes:
        """The payload cached at ``step``."""
        query = select(_CHECKPOINTS.c.payload).where(
            _CHECKPOINTS.c.session_id == session_id, _CHECKPOINTS.c.step == step
        )
        with translate_errors("reading a checkpoint"), self.db.engine.connect() as conn:
            payload = conn.execute(query).scalar_one_or_none()
        if payload is None:
            raise StoreError(f"session {session_id} has no checkpoint at step {step}")
        return bytes(payload)

    # -- plumbing ------------------------------------------------------------------------------

    @contextlib.contextmanager
    def _write(self, what: str) -> Iterator[Connection]:
        # The lock makes this process's writes one at a time; BEGIN IMMEDIATE (the writer engine)
        # takes SQLite's write lock up front, so a transaction never fails half-way as "locked".
        with self._lock, translate_errors(what), self.db.writer.connect() as conn, conn.begin():
            yield conn

    def _grouped(self, job: _Job) -> Any:
        """Run a job in a transaction shared with every job queued meanwhile: one commit for all.

        The caller returns only once its job is committed (or has failed). Whoever takes the
        writer lock commits the whole queue; the others find their job done when they get it.
        """
        with self._queue_lock:
            self._queue.append(job)
        with self._lock:
            if not job.done:
                with self._queue_lock:
                    batch, self._queue = self._queue, []
                self._commit(batch)
        if job.error is not None:
            raise job.error
        return job.result

    def _commit(self, batch: list[_Job]) -> None:
        try:
            try:
                with translate_errors(batch[0].what), self.db.writer.connect() as conn, conn.begin():
                    for job in batch:
                        try:
                            checked = job.check(conn)
                        except Exception as exc:  # refused before it wrote anything: only this job fails
                            job.error = exc
                            continue
                        job.result = job.write(conn, checked)
                self.group_commits += 1
                self.grouped_steps += sum(1 for job in batch if job.error is None)
            except Exception as exc:
                if len(batch) == 1:
                    batch[0].error, batch[0].result = exc, None
                    return
                # Rolled back: commit each job on its own, so that one bad job fails alone.
                for job in batch:
                    job.error, job.result = None, None
                    self._commit([job])
        finally:
            for job in batch:
                if job.error is None and job.result is None:  # interrupted before it committed
                    job.error = StoreError(f"{job.what}: not committed")
                job.done = True

    @staticmethod
    def _get(conn: Connection, session_id: str) -> SessionInfo:
        row = conn.execute(_GET_SESSION, {"sid": session_id}).mappings().first()
        if row is None:
            raise SessionNotFound(session_id)
        return _session_info(row)

    @staticmethod
    def _check_next(info: SessionInfo, step: int) -> None:
        if info.status == "ended":
            raise StoreError(f"session {info.id} has ended; no more steps can be stored")
        if step != info.step_count:
            raise StoreError(
                f"session {info.id} has {info.step_count} steps; the next one is step {info.step_count}, "
                f"not step {step}"
            )


def _aware(value: datetime | None, name: str) -> Any:
    if value is None:
        return None
    if value.tzinfo is None:
        raise StoreError(f"{name} must be an aware datetime (UTC), got naive {value!r}")
    return value.astimezone(UTC)
