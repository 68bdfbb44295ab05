"""Running sessions: countdowns with server-side deadlines, decisions, time-outs, pause/resume/end.

The rules, in one place:

- Each running session has one pending proposal, with an id (``"<session>:<step>"``) and an
  absolute deadline ``proposed_at + countdown`` (none when the countdown is ``None``).
- A decision names the proposal it answers. ``None`` or the proposed action accepts, another action
  overrides. The first decision wins: the step is executed, learnt from and committed, then the
  next proposal is made, the step and that proposal (with its deadline) are committed in one
  transaction, and only then are the answer given and the events published.
- At the deadline the proposal runs (``timed_out``, a passive acceptance). Time-outs are applied by
  a timer thread and, lazily, by every request that touches the session, so a late timer never
  lets a decision slip in after the deadline.
- An identical repeat of the decision taken returns the same outcome; any other decision on a
  decided or timed-out proposal is a :class:`Conflict` that says what happened.
- Pausing stops the countdown (the proposal stays, without a deadline); resuming gives it a fresh
  one. After a restart a session is rebuilt from its log (storage's ``resume_interaction``); its
  pending proposal keeps its id and deadline, or gets a fresh countdown if that passed meanwhile.

Everything here is plain Python and blocking: call it from worker threads, never the event loop.
"""

from __future__ import annotations

import heapq
import logging
import threading
from collections import OrderedDict, deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from typing import Any

from app.domain import ACTION_NAMES, Action, Decision
from app.engine import Interaction, StepRecord
from app.live.broker import Broker, Event, EventKind
from app.live.clock import Clock, SystemClock
from app.live.errors import Conflict, InvalidRequest
from app.live.views import DecisionView, ProposalView, StepView, scores_dict, state_dict
from app.store import (
    InvalidSpec,
    SessionInfo,
    SessionNotFound,
    SessionSpec,
    Store,
    StoreError,
    resume_interaction,
    start_session,
)
from app.store.repository import Pending

log = logging.getLogger(__name__)

#: Decisions remembered per session for idempotent repeats (older ones are looked up in the log).
REMEMBERED_DECISIONS = 256


def to_datetime(t: float | None) -> datetime | None:
    """Epoch seconds as an aware UTC datetime."""
    return None if t is None else datetime.fromtimestamp(t, UTC)


def to_epoch(d: datetime | None) -> float | None:
    """An aware (or naive UTC) datetime as epoch seconds."""
    if d is None:
        return None
    if d.tzinfo is None:
        d = d.replace(tzinfo=UTC)
    return d.timestamp()


def proposal_id_for(session_id: str, step: int) -> str:
    """The id of a session's proposal for a step: stable across a restart (replay is deterministic)."""
    return f"{session_id}:{step}"


@dataclass(frozen=True, slots=True)
class Snapshot:
    """Everything a page needs to draw a session from scratch, as of event ``seq``."""

    seq: int
    session: SessionInfo
    proposal: ProposalView | None
    history: list[StepView]
    server_time: float


class _Totals:
    """Cumulative counts for the charts."""

    def __init__(self) -> None:
        self.interventions = 0
        self.proposed = dict.fromkeys(ACTION_NAMES, 0)

    def add(self, proposed: str, intervened: bool) -> tuple[int, dict[str, int]]:
        self.proposed[proposed] += 1
        self.interventions += int(intervened)
        return self.interventions, dict(self.proposed)


class LiveSession:
    """One session in memory: its interaction, pending proposal and recent history."""

    def __init__(self, info: SessionInfo, interaction: Interaction, history: int) -> None:
        self.lock = threading.RLock()
        self.info = info
        self.interaction = interaction
        self.proposal: ProposalView | None = None
        self.decided: OrderedDict[str, DecisionView] = OrderedDict()
        self.history: deque[StepView] = deque(maxlen=history)
        self.totals = _Totals()
        self.seq = 0

    @property
    def id(self) -> str:
        return str(self.info.id)

    @property
    def countdown_s(self) -> float | None:
        return self.info.spec.countdown_s

    def remember(self, outcome: DecisionView) -> None:
        self.decided[outcome.step.proposal_id] = outcome
        while len(self.decided) > REMEMBERED_DECISIONS:
            self.decided.popitem(last=False)


class LiveManager:
    """All running sessions of one process; thread-safe."""

    def __init__(
        self,
        store: Store,
        broker: Broker | None = None,
        *,
        clock: Clock | None = None,
        default_countdown_s: float | None = 3.0,
        history_steps: int = 400,
        workers: int = 8,
    ) -> None:
        self.store = store
        self.broker = broker or Broker()
        self.clock: Clock = clock or SystemClock()
        self.default_countdown_s = default_countdown_s
        self.history_steps = history_steps
        self._sessions: dict[str, LiveSession] = {}
        self._loading: dict[str, threading.Lock] = {}
        self._registry_lock = threading.Lock()
        self._timers: list[tuple[float, str, str]] = []
        self._timer_cv = threading.Condition()
        self._stopping = False
        self._timer_thread: threading.Thread | None = None
        self._executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sparc-live")
        subscribe = getattr(self.clock, "subscribe", None)
        if callable(subscribe):
            subscribe(self._wake)

    # == lifecycle ================================================================================

    def start(self) -> None:
        """Start the timer and reload the sessions that were running (in the background)."""
        self._timer_thread = threading.Thread(target=self._timer_loop, name="sparc-live-timer", daemon=True)
        self._timer_thread.start()
        for info in self.store.list_sessions():
            if info.status == "running":
                self._executor.submit(self._warm, str(info.id))

    def stop(self) -> None:
        """Stop the timer and the workers, close every event stream."""
        with self._timer_cv:
            self._stopping = True
            self._timer_cv.notify_all()
        if self._timer_thread is not None:
            self._timer_thread.join(timeout=5)
        self._executor.shutdown(wait=True, cancel_futures=True)
        self.broker.close()

    # == sessions =================================================================================

    def create(self, spec: SessionSpec) -> SessionInfo:
        """Create a session, make its first proposal and start its countdown."""
        try:
            info, interaction = start_session(self.store, spec)
        except InvalidSpec as exc:
            raise InvalidRequest(str(exc)) from None
        except StoreError as exc:  # e.g. a pretrained model that is missing or does not fit
            raise InvalidRequest(str(exc)) from None
        live = LiveSession(info, interaction, self.history_steps)
        with live.lock:
            self._propose_locked(live)
            with self._registry_lock:
                self._sessions[live.id] = live
        return live.info

    def get(self, session_id: str) -> SessionInfo:
        """A session's current record (applying a due time-out first)."""
        live = self._live(session_id)
        if live is None:
            return self.store.get_session(session_id)
        with live.lock:
            self._expire_locked(live)
            return live.info

    def list_sessions(self) -> list[SessionInfo]:
        """Every session, newest first, with the in-memory ones up to date."""
        self.expire_due()
        return list(self.store.list_sessions())

    def proposal(self, session_id: str) -> ProposalView:
        """The pending proposal; :class:`Conflict` when the session is paused or ended."""
        live = self._require(session_id)
        with live.lock:
            self._expire_locked(live)
            if live.info.status != "running" or live.proposal is None:
                raise Conflict(f"session {session_id} is {live.info.status}: it has no pending proposal")
            return live.proposal

    def snapshot(self, session_id: str) -> Snapshot:
        """The session as of now, for a new event stream or a page."""
        live = self._live(session_id)
        if live is None:  # an ended session: straight from the log
            info = self.store.get_session(session_id)
            return Snapshot(0, info, None, self.history(session_id)[-self.history_steps :], self.clock.now())
        with live.lock:
            self._expire_locked(live)
            proposal = live.proposal if live.info.status == "running" else None
            return Snapshot(live.seq, live.info, proposal, list(live.history), self.clock.now())

    def history(self, session_id: str) -> list[StepView]:
        """Every executed step of a session, from the log."""
        rows = self.store.steps(session_id)
        totals = _Totals()
        return [self._step_from_row(session_id, row, totals) for row in rows]

    # == decisions ================================================================================

    def decide(
        self,
        session_id: str,
        proposal_id: str,
        action: str | int | None,
        *,
        response_time_ms: float | None = None,
    ) -> DecisionView:
        """Apply a supervisor's decision to a proposal (``None`` or the proposed action accepts)."""
        try:
            requested = None if action is None else Action.parse(action)
        except ValueError as exc:
            raise InvalidRequest(str(exc)) from None
        live = self._require(session_id)
        with live.lock:
            self._expire_locked(live)
            previous = live.decided.get(proposal_id)
            if previous is None:
                previous = self._decided_in_log(live, proposal_id)
            if previous is not None:
                return self._repeat(previous, proposal_id, requested)
            if live.info.status != "running":
                raise Conflict(f"session {session_id} is {live.info.status}: it takes no decisions")
            pending = live.proposal
            if pending is None or proposal_id != pending.proposal_id:
                current = pending.proposal_id if pending else "none"
                raise Conflict(
                    f"proposal {proposal_id!r} is not pending; the pending proposal is {current!r}"
                )
            now = self.clock.now()
            proposed = Action.parse(pending.action)
            answer = int(proposed if requested is None else requested)
            rt = (
                response_time_ms
                if response_time_ms is not None
                else max(0.0, (now - pending.proposed_at) * 1000)
            )
            requested_label = None if requested is None else requested.label
            return self._execute_locked(live, Decision(answer, rt), decided_at=now, requested=requested_label)

    def expire_due(self) -> int:
        """Apply every time-out that is due now (the timer does this; tests call it by hand)."""
        now = self.clock.now()
        with self._registry_lock:
            sessions = list(self._sessions.values())
        expired = 0
        for live in sessions:
            p = live.proposal
            if p is not None and p.deadline is not None and p.deadline <= now:
                with live.lock:
                    expired += self._expire_locked(live)
        return expired

    # == pause / resume / end =====================================================================

    def pause(self, session_id: str) -> SessionInfo:
        """Stop the countdown; the proposal stays pending without a deadline (idempotent)."""
        live = self._require(session_id)
        with live.lock:
            self._expire_locked(live)
            status = live.info.status
            if status == "ended":
                raise Conflict(f"session {session_id} has ended: it cannot be paused")
            if status == "paused":
                return live.info
            live.info = self.store.set_status(session_id, "paused")
            if live.proposal is not None:
                live.proposal = replace(live.proposal, deadline=None)
                self._persist_pending(live)
            self._emit(live, "status", live.info)
            return live.info

    def resume(self, session_id: str) -> SessionInfo:
        """Restart the countdown of a paused session with a fresh deadline (idempotent)."""
        live = self._require(session_id)
        with live.lock:
            status = live.info.status
            if status == "ended":
                raise Conflict(f"session {session_id} has ended: it cannot be resumed")
            if status == "running":
                return live.info
            live.info = self.store.set_status(session_id, "running")
            self._emit(live, "status", live.info)
            self._restart_countdown_locked(live)
            return live.info

    def end(self, session_id: str) -> SessionInfo:
        """End a session: no more proposals (idempotent)."""
        live = self._live(session_id)
        if live is None:
            info = self.store.get_session(session_id)
            if info.status != "ended":
                info = self.store.set_status(session_id, "ended")
            return info
        with live.lock:
            self._expire_locked(live)
            if live.info.status == "ended":
                return live.info
            live.info = self.store.set_status(session_id, "ended")
            live.proposal = None
            self._emit(live, "status", live.info)
            return live.info

    # == the step, under the session's lock =======================================================

    def _execute_locked(
        self, live: LiveSession, decision: Decision, *, decided_at: float, requested: str | None
    ) -> DecisionView:
        pending = live.proposal
        assert pending is not None
        try:
            record = live.interaction.decide(decision)
            # The next proposal is made before the commit, so that the step and the proposal that
            # follows it (id and deadline) are one transaction: one durable commit per decision.
            next_proposal = self._new_proposal(live)
            info = self.store.append_step(
                live.id,
                record,
                proposal_id=pending.proposal_id,
                proposed_at=to_datetime(pending.proposed_at),
                deadline=to_datetime(pending.deadline),
                decided_at=to_datetime(decided_at),
                next_pending=_pending(next_proposal),
            )
        except Exception:
            # The interaction may have moved on without the commit: rebuild it from the log.
            self._evict(live)
            raise
        live.info = info
        step = self._step_view(live, record, pending.proposal_id, decided_at)
        live.history.append(step)
        live.proposal = next_proposal
        # Only now, after the commit, is anything about the step shown.
        self._emit(live, "step", (step, info))
        self._emit(live, "proposal", next_proposal)
        self._schedule(next_proposal, live.id)
        outcome = DecisionView(step=step, next_proposal=next_proposal, requested_action=requested)
        live.remember(outcome)
        return outcome

    def _expire_locked(self, live: LiveSession) -> int:
        """Run the pending proposal if its deadline passed; returns how many steps ran (0 or 1)."""
        p = live.proposal
        if live.info.status != "running" or p is None or p.deadline is None:
            return 0
        if self.clock.now() < p.deadline:
            return 0
        self._execute_locked(live, Decision(None, None), decided_at=p.deadline, requested=None)
        return 1

    def _new_proposal(self, live: LiveSession) -> ProposalView:
        """The learner's proposal for the next step, its countdown starting now (not yet shown)."""
        proposal = live.interaction.propose()
        step = live.interaction.step_index
        now = self.clock.now()
        countdown = live.countdown_s
        return ProposalView(
            proposal_id=proposal_id_for(live.id, step),
            step=step,
            state=state_dict(tuple(float(v) for v in live.interaction.observation)),
            action=Action(int(proposal.action)).label,
            scores=scores_dict(proposal.scores),
            confidence=float(proposal.confidence),
            proposed_at=now,
            deadline=None if countdown is None else now + countdown,
            countdown_s=countdown,
        )

    def _propose_locked(self, live: LiveSession) -> ProposalView | None:
        if live.info.status != "running":
            live.proposal = None
            return None
        live.proposal = self._new_proposal(live)
        self._persist_pending(live)
        self._emit(live, "proposal", live.proposal)
        self._schedule(live.proposal, live.id)
        return live.proposal

    def _restart_countdown_locked(self, live: LiveSession) -> None:
        if live.proposal is None:
            self._propose_locked(live)
            return
        now = self.clock.now()
        countdown = live.countdown_s
        live.proposal = replace(
            live.proposal, proposed_at=now, deadline=None if countdown is None else now + countdown
        )
        self._persist_pending(live)
        self._emit(live, "proposal", live.proposal)
        self._schedule(live.proposal, live.id)

    def _persist_pending(self, live: LiveSession) -> None:
        """Record the pending proposal and its deadline, so that a restart finds them.

        Used when a proposal is made or changed outside a decision (create, pause, resume,
        reload); after a decision the step's own transaction stores the next proposal.
        """
        p = live.proposal
        assert p is not None
        pending = _pending(p)
        self.store.set_pending(
            live.id,
            proposal_id=pending.proposal_id,
            step=pending.step,
            proposed_at=pending.proposed_at,
            deadline=pending.deadline,
        )
        live.info = replace(
            live.info,
            pending_proposal_id=pending.proposal_id,
            pending_step=pending.step,
            pending_proposed_at=pending.proposed_at,
            pending_deadline=pending.deadline,
        )

    def _emit(self, live: LiveSession, kind: EventKind, data: Any) -> None:
        # Called under the session's lock after the commit: streams see events in commit order.
        live.seq += 1
        self.broker.publish(Event(live.id, live.seq, kind, data))

    def _repeat(self, previous: DecisionView, proposal_id: str, requested: Action | None) -> DecisionView:
        step = previous.step
        when = to_datetime(step.decided_at)
        at = f" at {when.isoformat()}" if when else ""
        if step.decision == "timed_out":
            raise Conflict(
                f"proposal {proposal_id!r} timed out{at}: the proposed {step.proposed_action} ran "
                "(a passive acceptance)"
            )
        wanted = step.proposed_action if requested is None else requested.label
        if wanted == step.executed_action:
            return previous
        raise Conflict(
            f"proposal {proposal_id!r} was already decided{at}: {step.decision}, "
            f"{step.executed_action} ran (the proposal was {step.proposed_action})"
        )

    def _decided_in_log(self, live: LiveSession, proposal_id: str) -> DecisionView | None:
        """A decision older than the in-memory window, looked up in the log."""
        prefix = f"{live.id}:"
        if not proposal_id.startswith(prefix):
            return None
        try:
            step = int(proposal_id[len(prefix) :])
        except ValueError:
            return None
        if not 0 <= step < live.interaction.step_index:
            return None
        views = self.history(live.id)
        if step >= len(views):
            return None
        nxt = live.proposal if step + 1 == live.interaction.step_index else None
        return DecisionView(step=views[step], next_proposal=nxt)

    def _step_view(
        self, live: LiveSession, record: StepRecord, proposal_id: str, decided_at: float
    ) -> StepView:
        proposed = Action(record.proposed_action).label
        interventions, counts = live.totals.add(proposed, record.intervened)
        return StepView(
            step=record.step,
            proposal_id=proposal_id,
            state=state_dict(record.state),
            proposed_action=proposed,
            scores=scores_dict(record.scores),
            confidence=record.confidence,
            decision=record.decision,
            executed_action=Action(record.executed_action).label,
            intervened=record.intervened,
            state_after=state_dict(record.state_after),
            decided_at=decided_at,
            response_time_ms=record.response_time_ms,
            interventions=interventions,
            proposed_counts=counts,
        )

    def _step_from_row(self, session_id: str, row: Any, totals: _Totals) -> StepView:
        proposed = _label(row.proposed_action)
        interventions, counts = totals.add(proposed, bool(row.intervened))
        pid = getattr(row, "proposal_id", None) or proposal_id_for(session_id, int(row.step))
        return StepView(
            step=int(row.step),
            proposal_id=str(pid),
            state=state_dict(_state(row, "")),
            proposed_action=proposed,
            scores=scores_dict(_scores(row)),
            confidence=float(row.confidence),
            decision=str(row.decision),
            executed_action=_label(row.executed_action),
            intervened=bool(row.intervened),
            state_after=state_dict(_state(row, "_after")),
            decided_at=to_epoch(getattr(row, "decided_at", None)),
            response_time_ms=getattr(row, "response_time_ms", None),
            interventions=interventions,
            proposed_counts=counts,
        )

    # == registry =================================================================================

    def _require(self, session_id: str) -> LiveSession:
        live = self._live(session_id)
        if live is None:
            info = self.store.get_session(session_id)  # raises SessionNotFound
            raise Conflict(f"session {session_id} is {info.status}")
        return live

    def _live(self, session_id: str) -> LiveSession | None:
        """The in-memory session, loading it from the log if needed; ``None`` if it has ended."""
        with self._registry_lock:
            live = self._sessions.get(session_id)
            if live is not None:
                return live
            loading = self._loading.setdefault(session_id, threading.Lock())
        with loading:
            try:
                with self._registry_lock:
                    live = self._sessions.get(session_id)
                if live is not None:
                    return live
                info = self.store.get_session(session_id)  # raises SessionNotFound
                if info.status == "ended":
                    return None
                live = self._load(info)
                with self._registry_lock:
                    self._sessions[session_id] = live
                return live
            finally:
                with self._registry_lock:
                    self._loading.pop(session_id, None)

    def _load(self, info: SessionInfo) -> LiveSession:
        """Rebuild a session from its log after a restart (or an eviction)."""
        sid = str(info.id)
        interaction = resume_interaction(self.store, sid)
        live = LiveSession(info, interaction, self.history_steps)
        for view in self.history(sid)[-self.history_steps :]:
            live.history.append(view)
        live.totals.interventions = live.history[-1].interventions if live.history else 0
        if live.history:
            live.totals.proposed = dict(live.history[-1].proposed_counts)
        with live.lock:
            if info.status == "running":
                deadline = to_epoch(info.pending_deadline)
                proposed_at = to_epoch(info.pending_proposed_at)
                self._propose_locked(live)
                p = live.proposal
                keep = deadline is not None and deadline > self.clock.now() and p is not None
                if keep and p is not None and info.pending_proposal_id == p.proposal_id:
                    live.proposal = replace(p, proposed_at=proposed_at or p.proposed_at, deadline=deadline)
                    self._persist_pending(live)
                    self._schedule(live.proposal, sid)
            elif info.status == "paused":
                proposal = interaction.propose()
                step = interaction.step_index
                live.proposal = ProposalView(
                    proposal_id=proposal_id_for(sid, step),
                    step=step,
                    state=state_dict(tuple(float(v) for v in interaction.observation)),
                    action=Action(int(proposal.action)).label,
                    scores=scores_dict(proposal.scores),
                    confidence=float(proposal.confidence),
                    proposed_at=self.clock.now(),
                    deadline=None,
                    countdown_s=info.spec.countdown_s,
                )
        return live

    def _evict(self, live: LiveSession) -> None:
        with self._registry_lock:
            if self._sessions.get(live.id) is live:
                del self._sessions[live.id]

    def _warm(self, session_id: str) -> None:
        try:
            self._live(session_id)
        except Exception:  # a broken session must not stop the others from loading
            log.exception("could not resume session %s", session_id)

    # == the timer ================================================================================

    def _schedule(self, proposal: ProposalView | None, session_id: str) -> None:
        if proposal is None or proposal.deadline is None:
            return
        with self._timer_cv:
            heapq.heappush(self._timers, (proposal.deadline, session_id, proposal.proposal_id))
            if self._timers[0][2] == proposal.proposal_id:
                self._timer_cv.notify()

    def _wake(self) -> None:
        with self._timer_cv:
            self._timer_cv.notify()

    def _timer_loop(self) -> None:
        while True:
            due: list[str] = []
            with self._timer_cv:
                if self._stopping:
                    return
                now = self.clock.now()
                while self._timers and self._timers[0][0] <= now:
                    _deadline, sid, _pid = heapq.heappop(self._timers)
                    due.append(sid)
                if not due:
                    wait = self._timers[0][0] - now if self._timers else 1.0
                    # Capped: a fake clock jumps without the timer's wait knowing.
                    self._timer_cv.wait(timeout=min(max(wait, 0.001), 1.0))
                    continue
            for sid in dict.fromkeys(due):
                try:
                    self._executor.submit(self._expire_one, sid)
                except RuntimeError:  # the executor is shutting down
                    return

    def _expire_one(self, session_id: str) -> None:
        try:
            with self._registry_lock:
                live = self._sessions.get(session_id)
            if live is not None:
                with live.lock:
                    self._expire_locked(live)
        except Exception:
            log.exception("time-out of session %s failed", session_id)


def _pending(p: ProposalView) -> Pending:
    """A proposal as the session row stores it."""
    return Pending(
        proposal_id=p.proposal_id,
        step=p.step,
        proposed_at=datetime.fromtimestamp(p.proposed_at, UTC),
        deadline=to_datetime(p.deadline),
    )


def _label(action: Any) -> str:
    if isinstance(action, str):
        return Action.parse(action).label
    return Action(int(action)).label


def _state(row: Any, suffix: str) -> tuple[float, float, float]:
    if suffix == "" and hasattr(row, "state"):
        return tuple(row.state)
    if suffix == "_after" and hasattr(row, "state_after"):
        return tuple(row.state_after)
    return (
        float(getattr(row, f"performance{suffix}")),
        float(getattr(row, f"engagement{suffix}")),
        float(getattr(row, f"motivation{suffix}")),
    )


def _scores(row: Any) -> tuple[float, ...]:
    if hasattr(row, "scores"):
        return tuple(float(s) for s in row.scores)
    return tuple(float(getattr(row, f"score_{name}")) for name in ACTION_NAMES)


__all__ = ["LiveManager", "LiveSession", "SessionNotFound", "Snapshot"]
