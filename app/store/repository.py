"""The store: sessions and their decision logs in one database, and the only door to it.

:class:`Store` is what the application layer, the live sessions, the CLI and the web layer call;
nobody else touches the database. Reads run on the caller's thread, concurrently. Every write goes
to the one writer thread (:mod:`app.store.writer`), which commits whatever has queued up in one
transaction; a write returns once it is durable. A decision's step, the session's counters and the
next pending proposal are one transaction.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence
from dataclasses import replace
from datetime import datetime
from typing import Any

from sqlalchemy import Select, func, insert, select, true, update
from sqlalchemy.engine import Connection

from app.domain import Action, Notice, ObservedBy, RobotStatus, SessionSpec, Status
from app.engine import StepRecord
from app.store.accounts import Accounts
from app.store.checkpoints import CheckpointStore
from app.store.database import Database, new_id, translate_errors, utcnow
from app.store.errors import SessionNotFound, StepNotFound, StepNotRun, StoreError
from app.store.leases import Leases
from app.store.queries import LogQueries
from app.store.records import Observation, Pending, PendingLike, SessionInfo
from app.store.rows import (
    ADVANCE,
    ADVANCE_FROM,
    CHECKPOINTS,
    GET_SESSION,
    INSERT_ONE_STEP,
    INSERT_STEP,
    OBSERVATIONS,
    SESSIONS,
    STATE_COLUMNS,
    STEPS,
    aware,
    notice_value,
    observation_of,
    pending_params,
    plain,
    record_of,
    session_of,
    step_values,
    tallied_steps,
)
from app.store.studies import Studies
from app.store.writer import Writer

# -- the store ------------------------------------------------------------------------------------


class Store(LogQueries, CheckpointStore):
    """Sessions, steps and checkpoints of one database; reads on any thread, writes on one.

    The reads that export, retraining and warnings make are :class:`~app.store.queries.LogQueries`;
    the checkpoint cache is :class:`~app.store.checkpoints.CheckpointStore`.
    """

    def __init__(self, db: Database, *, shared: bool = False) -> None:
        """``shared``: other server processes write to this database too (leases on); on a SQLite
        file this process's writes then take turns with theirs (``app/store/between.py``)."""
        self.db = db
        db.check_file()  # remember which file this is: one deleted or replaced later is noticed
        self._writer = Writer(db.writer, before_commit=db.check_file, turns=db.turns() if shared else None)
        self.accounts = Accounts(db, self._writer)
        self.studies = Studies(db, self._writer)
        """Users, tokens, browser sessions and sign-in links (the same writer)."""
        self.leases = Leases(db, self._writer)
        """Which server process drives each live session (``app/store/leases.py``)."""

    @property
    def commits(self) -> int:
        """Transactions the writer has committed so far (each may carry many writes)."""
        return self._writer.batches

    def close(self) -> None:
        """Finish the queued writes, stop the writer and close every connection (idempotent)."""
        self._writer.close()
        self.db.dispose()

    # -- reads ---------------------------------------------------------------------------------

    def get_session(self, session_id: str) -> SessionInfo:
        """The session's record; :class:`SessionNotFound` if there is none."""
        with translate_errors("reading a session"), self.db.engine.connect() as conn:
            return _get(conn, session_id)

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
        owner: str | None = None,
        limit: int | None = None,
        offset: int = 0,
        newest_first: bool = False,
    ) -> list[SessionInfo]:
        """Sessions, oldest first (or newest), filtered (each filter takes a value or several), a page."""
        query: Select[Any] = select(SESSIONS)
        for column, wanted in (
            (SESSIONS.c.profile, profile),
            (SESSIONS.c.learner, learner),
            (SESSIONS.c.condition, condition),
            (SESSIONS.c.status, status),
            (SESSIONS.c.id, ids),
            (SESSIONS.c.owner, owner),
        ):
            if wanted is not None:
                values = [wanted] if isinstance(wanted, str) else list(wanted)
                query = query.where(column.in_([str(v) for v in values]))
        if since is not None:
            query = query.where(SESSIONS.c.created_at >= aware(since, "since"))
        if until is not None:
            query = query.where(SESSIONS.c.created_at < aware(until, "until"))
        if newest_first:
            query = query.order_by(SESSIONS.c.created_at.desc(), SESSIONS.c.id.desc())
        else:
            query = query.order_by(SESSIONS.c.created_at, SESSIONS.c.id)
        if limit is not None:
            query = query.limit(limit)
        if offset:
            query = query.offset(offset)
        with translate_errors("listing sessions"), self.db.engine.connect() as conn:
            return [session_of(row) for row in conn.execute(query).mappings()]

    def steps(self, session_id: str, *, start: int = 0, excluded_only: bool = False) -> list[StepRecord]:
        """The session's decision log from ``start``, in order, as the engine's records."""
        steps = tallied_steps(session_id)
        query = select(steps).where(steps.c.step >= start).order_by(steps.c.step)
        if excluded_only:  # what resume replays the forgetting of
            query = query.where(steps.c.excluded == true())
        with translate_errors("reading steps"), self.db.engine.connect() as conn:
            _get(conn, session_id)
            return [record_of(row) for row in conn.execute(query).mappings()]

    # -- writes --------------------------------------------------------------------------------

    def count_sessions(self, *, status: str | None = None, owner: str | None = None) -> int:
        """How many sessions there are (of ``status``, of ``owner``)."""
        query = select(func.count()).select_from(SESSIONS)
        if status is not None:
            query = query.where(SESSIONS.c.status == str(status))
        if owner is not None:
            query = query.where(SESSIONS.c.owner == owner)
        with translate_errors("counting sessions"), self.db.engine.connect() as conn:
            return int(conn.execute(query).scalar_one())

    def create_session(
        self,
        spec: SessionSpec,
        *,
        session_id: str | None = None,
        created_at: datetime | None = None,
        owner: str | None = None,
    ) -> SessionInfo:
        """Store a new running session with no steps (``owner``: the username of who created it)."""
        spec = spec.validate()
        values = {
            "id": session_id or new_id(),
            **{name: plain(value) for name, value in spec.as_dict().items()},
            "created_at": aware(created_at, "created_at") if created_at else utcnow(),
            "ended_at": None,
            "status": Status.RUNNING.value,
            "step_count": 0,
            "interventions": 0,
            "owner": owner,
        }

        def write(conn: Connection) -> SessionInfo:
            conn.execute(insert(SESSIONS).values(**values))
            return _get(conn, values["id"])

        return self._writer.run(write, "creating a session")

    def append_step(
        self,
        session_id: str,
        record: StepRecord,
        *,
        expert: Action | None = None,
        next_pending: PendingLike | None = None,
        known: SessionInfo | None = None,
    ) -> SessionInfo:
        """Durably store one executed step, update the counters, set the next pending proposal.

        One transaction: the step row, ``step_count`` and ``interventions``, and the pending
        proposal (``next_pending``, which must be for the following step; ``None`` clears it).
        ``expert``: what the expert would have done on the step's state (``docs/coaching.md``;
        computed by the sessions layer, ``None``: not known). ``known``: the session as the caller
        last had it from the store (the live layer's copy); it is not read again, and the counters
        move only if the row is still at that step.
        """
        values = step_values(session_id, record, expert)
        if next_pending is not None and next_pending.step != record.step + 1:
            raise StoreError(
                f"the pending proposal after step {record.step} is for step {record.step + 1}, "
                f"not step {next_pending.step}"
            )
        intervened = int(bool(record.intervened))
        params = {"sid": session_id, "n_steps": 1, "n_interventions": intervened}
        params.update(pending_params(next_pending))
        stored = None if next_pending is None else Pending.of(next_pending)

        def write(conn: Connection) -> SessionInfo:
            info = _advance(conn, known, record.step, params)
            INSERT_ONE_STEP.run(conn, values)
            # What the row now holds, without reading it back (every write goes through here).
            return replace(
                info,
                step_count=info.step_count + 1,
                interventions=info.interventions + intervened,
                pending=stored,
            )

        return self._writer.run(write, f"storing step {record.step}")

    def append_steps(
        self, session_id: str, records: Iterable[StepRecord], experts: Sequence[Action] | None = None
    ) -> SessionInfo:
        """Store many steps in one transaction (batch runs such as ``sparc simulate --db``);
        ``experts``: the expert's choice at each (as for :meth:`append_step`; ``None``: not known)."""
        records = list(records)
        for previous, record in itertools.pairwise(records):
            if record.step != previous.step + 1:
                raise StoreError(
                    f"steps must be consecutive: expected step {previous.step + 1}, got {record.step}"
                )
        if experts is not None and len(experts) != len(records):
            raise StoreError(f"{len(experts)} expert actions for {len(records)} steps")
        rows = [
            step_values(session_id, r, None if experts is None else experts[i]) for i, r in enumerate(records)
        ]
        params = {
            "sid": session_id,
            "n_steps": len(records),
            "n_interventions": sum(bool(r.intervened) for r in records),
            **pending_params(None),
        }

        def write(conn: Connection) -> SessionInfo:
            info = _get(conn, session_id)
            if not records:
                return info
            _check_next(info, records[0].step)
            conn.execute(INSERT_STEP, rows)
            conn.execute(ADVANCE, params)
            return _get(conn, session_id)

        return self._writer.run(write, f"storing {len(records)} steps")

    def set_pending(self, session_id: str, pending: PendingLike) -> SessionInfo:
        """Record the proposal awaiting a decision (its id and deadline survive a restart)."""
        values = pending_params(pending)

        def write(conn: Connection) -> SessionInfo:
            info = _get(conn, session_id)
            _check_next(info, pending.step)
            _set_pending(conn, session_id, values)
            return _get(conn, session_id)

        return self._writer.run(write, "storing the pending proposal")

    def set_status(
        self,
        session_id: str,
        status: Status | str,
        *,
        pending: PendingLike | None = None,
        notice: Notice | None = None,
    ) -> SessionInfo:
        """Pause, resume or end a session, with its pending proposal as it now stands and, for a
        pause the supervisor did not make, the notice that says why (``None`` clears it).

        Ending sets ``ended_at``, clears the pending proposal and is final.
        """
        try:
            wanted: Status = Status.parse(status)
        except ValueError as exc:
            raise StoreError(str(exc)) from None
        params = pending_params(None if wanted is Status.ENDED else pending)

        def write(conn: Connection) -> SessionInfo:
            info = _get(conn, session_id)
            if info.status is Status.ENDED and wanted is not Status.ENDED:
                raise StoreError(f"session {session_id} has ended; it cannot be {wanted} again")
            values: dict[str, Any] = {"status": wanted.value, "notice": notice_value(notice)}
            if wanted is Status.ENDED and info.ended_at is None:
                values["ended_at"] = utcnow()
            if info.status is not Status.ENDED:
                values.update(
                    pending_proposal_id=params["p_id"],
                    pending_step=params["p_step"],
                    pending_proposed_at=params["p_at"],
                    pending_deadline=params["p_deadline"],
                )
            conn.execute(update(SESSIONS).where(SESSIONS.c.id == session_id).values(**values))
            return _get(conn, session_id)

        return self._writer.run(write, f"setting the status to {wanted}")

    def finish_step(
        self,
        session_id: str,
        step: int,
        *,
        state_after: tuple[float, float, float] | None = None,
        robot_status: RobotStatus | None = None,
        robot_done_at: datetime | None = None,
        next_pending: PendingLike | None = None,
    ) -> tuple[StepRecord, SessionInfo]:
        """Complete the session's last step once the world answered, with the proposal that follows.

        A later write on a stored step (``docs/robots.md``): the robot's answer (``robot_status``,
        ``robot_done_at``) and, for an observed child, the state after the action (and the reward,
        the change in performance, derived from it); one transaction with the next pending
        proposal (``None`` leaves the session without one).
        """
        if next_pending is not None and next_pending.step != step + 1:
            raise StoreError(
                f"the pending proposal after step {step} is for step {step + 1}, not {next_pending.step}"
            )
        values: dict[str, Any] = {}
        if robot_status is not None:
            values["robot_status"] = RobotStatus(robot_status).value
            values["robot_done_at"] = aware(robot_done_at, "robot_done_at")
        params = pending_params(next_pending)

        def write(conn: Connection) -> tuple[StepRecord, SessionInfo]:
            info = _get(conn, session_id)
            if step != info.step_count - 1:
                raise StoreError(f"step {step} is not the session's last step (it has {info.step_count})")
            record = _step(conn, info, step)
            changes = dict(values)
            if state_after is not None:
                changes.update(
                    {f"{c}_after": float(v) for c, v in zip(STATE_COLUMNS, state_after, strict=True)}
                )
                changes["reward"] = float(state_after[0]) - float(record.state[0])
            where = (STEPS.c.session_id == session_id, STEPS.c.step == step)
            if changes:
                conn.execute(update(STEPS).where(*where).values(**changes))
            if info.status is not Status.ENDED:
                _set_pending(conn, session_id, params)
            return _step(conn, info, step), _get(conn, session_id)

        return self._writer.run(write, f"finishing step {step}")

    def set_observers(self, session_id: str, usernames: Sequence[str]) -> SessionInfo:
        """Give the session to these people to code its child (replacing whom it was given to);
        each must be a person who is here (:class:`StoreError` names one who is not)."""
        names = list(dict.fromkeys(usernames))
        here = {u.username for u in self.accounts.users()}
        missing = [name for name in names if name not in here]
        if missing:
            raise StoreError(f"no such person: {', '.join(missing)}")

        def write(conn: Connection) -> SessionInfo:
            _get(conn, session_id)
            conn.execute(update(SESSIONS).where(SESSIONS.c.id == session_id).values(observers=names or None))
            return _get(conn, session_id)

        return self._writer.run(write, "giving the session to its observers")

    def add_observation(self, session_id: str, observation: Observation) -> Observation:
        """Keep one observation of a session's child (refused once the session has ended)."""
        values = {
            "session_id": session_id,
            "at": aware(observation.at, "at"),
            **{c: float(v) for c, v in zip(STATE_COLUMNS, observation.state, strict=True)},
            "source": ObservedBy(observation.source).value,
            "coder": observation.coder,
        }

        def write(conn: Connection) -> Observation:
            info = _get(conn, session_id)
            if info.status is Status.ENDED:
                raise StoreError(f"session {session_id} has ended; it takes no more observations")
            conn.execute(insert(OBSERVATIONS).values(**values))
            return observation

        return self._writer.run(write, "storing an observation")

    def observations(
        self, session_id: str, *, latest: int | None = None, since: datetime | None = None
    ) -> list[Observation]:
        """The session's observations, oldest first (``latest``: only the last so many; ``since``:
        only those at or after it)."""
        query = select(OBSERVATIONS).where(OBSERVATIONS.c.session_id == session_id)
        if since is not None:
            query = query.where(OBSERVATIONS.c.at >= aware(since, "since"))
        if latest is not None:
            query = query.order_by(OBSERVATIONS.c.at.desc(), OBSERVATIONS.c.id.desc()).limit(latest)
        else:
            query = query.order_by(OBSERVATIONS.c.at, OBSERVATIONS.c.id)
        with translate_errors("reading observations"), self.db.engine.connect() as conn:
            found = [observation_of(row) for row in conn.execute(query).mappings()]
        return found[::-1] if latest is not None else found

    def delete_session(self, session_id: str) -> None:
        """Remove a session with its steps and checkpoints."""

        def write(conn: Connection) -> None:
            _get(conn, session_id)
            for table in (CHECKPOINTS, STEPS, OBSERVATIONS):
                conn.execute(table.delete().where(table.c.session_id == session_id))
            conn.execute(SESSIONS.delete().where(SESSIONS.c.id == session_id))

        self._writer.run(write, "deleting a session")

    def exclude_step(
        self, session_id: str, step: int, *, reason: str, before_step: int, at: datetime
    ) -> tuple[StepRecord, bool]:
        """Mark a run step as excluded from learning (a later write on it); idempotent.

        ``before_step`` is the step that is pending now (the learner forgets just before learning
        from it). Returns the step as stored and whether this call excluded it (``False``: it
        already was; its first reason and time stay).
        """
        values = {
            "excluded": True,
            "exclusion_reason": reason,
            "excluded_at": aware(at, "excluded_at"),
            "excluded_before_step": int(before_step),
        }

        def write(conn: Connection) -> tuple[StepRecord, bool]:
            record = _step(conn, _get(conn, session_id), step)
            if record.excluded:
                return record, False
            where = (STEPS.c.session_id == session_id, STEPS.c.step == step)
            conn.execute(update(STEPS).where(*where).values(**values))
            return _step(conn, _get(conn, session_id), step), True

        return self._writer.run(write, f"excluding step {step}")


# -- helpers ------------------------------------------------------------------------------------


def _advance(conn: Connection, known: SessionInfo | None, step: int, params: dict[str, Any]) -> SessionInfo:
    """Move the session's counters on from ``step``; the session as it was before.

    With ``known`` (the caller's copy) one conditional ``UPDATE``; if the row is not where the copy
    says, the session is read and the precise error raised (the transaction then rolls back).
    """
    if (
        known is not None
        and known.id == params["sid"]
        and known.step_count == step
        and ADVANCE_FROM.run(conn, {**params, "at": step}) == 1
    ):
        return known
    info = _get(conn, params["sid"])
    _check_next(info, step)
    conn.execute(ADVANCE, params)
    return info


def _set_pending(conn: Connection, session_id: str, params: dict[str, Any]) -> None:
    """Replace the session's pending proposal (``pending_params``'s values)."""
    conn.execute(
        update(SESSIONS)
        .where(SESSIONS.c.id == session_id)
        .values(
            pending_proposal_id=params["p_id"],
            pending_step=params["p_step"],
            pending_proposed_at=params["p_at"],
            pending_deadline=params["p_deadline"],
        )
    )


def _get(conn: Connection, session_id: str) -> SessionInfo:
    row = conn.execute(GET_SESSION, {"sid": session_id}).mappings().first()
    if row is None:
        raise SessionNotFound(session_id)
    return session_of(row)


def _step(conn: Connection, info: SessionInfo, step: int) -> StepRecord:
    if 0 <= step < info.step_count:
        steps = tallied_steps(info.id)
        row = conn.execute(select(steps).where(steps.c.step == step)).mappings().first()
        if row is not None:
            return record_of(row)
    if step == info.step_count and info.status is not Status.ENDED:
        raise StepNotRun(
            f"step {step} is the pending proposal: it has not run yet, so nothing was learnt from it"
        )
    runs = f"steps 0 to {info.step_count - 1}" if info.step_count else "no steps"
    raise StepNotFound(f"session {info.id} has no step {step}: it has run {runs}")


def _check_next(info: SessionInfo, step: int) -> None:
    if info.status is Status.ENDED:
        raise StoreError(f"session {info.id} has ended; no more steps can be stored")
    if step != info.step_count:
        raise StoreError(
            f"session {info.id} has {info.step_count} steps; the next one is step {info.step_count}, "
            f"not step {step}"
        )
