"""The live sessions' facade: what the routes call. Commit first, then tell the session, then publish.

Each call takes the session's lock, applies a due time-out first (so a late timer never lets a
decision slip in after the deadline), asks the session's state machine (:mod:`app.live.session`)
what to do, commits that through the store, hands the committed result back to the session and
only then publishes events. A session is loaded from its log on first use after a restart
(:mod:`app.live.loading`): its pending proposal keeps its id and deadline, or gets a fresh countdown.

Everything here blocks: call it from worker threads, never from the event loop."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from datetime import UTC, datetime
from typing import Any, TypeVar

from app.config import DECISION_WORKERS
from app.domain import Action, Condition, Decision, SessionSpec, Status
from app.engine import StepRecord
from app.live.admission import Admission
from app.live.broker import Broker, Event, EventKind
from app.live.clock import Clock, SystemClock
from app.live.errors import Conflict, InvalidRequest
from app.live.loading import rebuild
from app.live.registry import Registry
from app.live.rounds import Settler
from app.live.session import Exclusion, LiveSession, Outcome, PendingProposal, judge_repeat, step_of
from app.live.snapshot import Snapshot
from app.live.timer import DeadlineTimer
from app.sessions.build import prior_sessions, start_session
from app.sessions.model_files import ModelShelf
from app.store import InvalidSpec, SessionInfo, StepNotRun, StorageUnavailable, Store, StoreError

log = logging.getLogger(__name__)
T = TypeVar("T")

#: The longest reason an exclusion may give.
REASON_MAX = 500


class LiveService:
    """All live sessions of one process; thread-safe."""

    def __init__(
        self,
        store: Store,
        broker: Broker | None = None,
        *,
        clock: Clock | None = None,
        history_steps: int = 400,
        workers: int = DECISION_WORKERS,
        shelf: ModelShelf | None = None,
        max_running_per_user: int | None = None,
        max_running: int | None = None,
        idle_pause_s: float | None = None,
    ) -> None:
        self.store = store
        self.shelf = shelf  # the models folder sessions choose a pretrained model from by name
        self.broker = broker or Broker()
        self.clock: Clock = clock or SystemClock()
        self.admission = Admission(
            self.clock,
            max_running_per_user=max_running_per_user,
            max_running=max_running,
            idle_pause_s=idle_pause_s,
        )
        self.history_steps = history_steps
        self.registry = Registry()
        self._executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sparc-live")
        self.settler = Settler()
        """Runs the learner's owed rounds while the workers are idle (``app/live/rounds.py``)."""
        self._timer = DeadlineTimer(self.clock, self._on_due)

    # == lifecycle ================================================================================

    def start(self) -> None:
        """Start the deadline timer and reload the sessions that were running (in the background)."""
        self._timer.start()
        for info in self.store.list_sessions(status=Status.RUNNING):
            self.submit(self._warm, info.id)

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> Future[T]:
        """Run ``fn`` on one of the live workers (the web layer's one hop per decision)."""
        return self.settler.submit(self._executor, fn, *args, **kwargs)  # the owed rounds wait for it

    def stop(self) -> None:
        """Stop the timer and the workers, close every event stream."""
        self._timer.stop()
        self._executor.shutdown(wait=True, cancel_futures=True)
        self.settler.close()
        self.broker.close()

    # == reads ====================================================================================

    def get(self, session_id: str) -> SessionInfo:
        """A session's current record (applying a due time-out first)."""
        live = self._live(session_id)
        if live is None:
            return self.store.get_session(session_id)
        with live.lock:
            self.admission.touch(live.id)
            self._expire(live)
            return live.info

    def owner(self, session_id: str) -> str | None:
        """Who created the session (from memory if it is live); :class:`SessionNotFound` if none."""
        live = self.registry.get(session_id)
        return live.owner if live is not None else self.store.get_session(session_id).owner

    def list_sessions(
        self, *, owner: str | None = None, limit: int | None = None, offset: int = 0, **filters: Any
    ) -> list[SessionInfo]:
        """Sessions (of ``owner``), oldest first, a page of them, with the time-outs due by now
        applied (and, for a live one, its attention figures)."""
        self.expire_due()
        found = self.store.list_sessions(owner=owner, limit=limit, offset=offset, **filters)
        return [self._attended(info) for info in found]

    def _attended(self, info: SessionInfo) -> SessionInfo:
        live = self.registry.get(info.id)
        if live is None:
            return info
        with live.lock:
            return replace(info, attention=live.info.attention)

    def proposal(self, session_id: str) -> PendingProposal:
        """The pending proposal; :class:`Conflict` when the session is paused or ended."""
        live = self._require(session_id)
        with live.lock:
            self.admission.touch(live.id)
            self._expire(live)
            if live.status is not Status.RUNNING or live.proposal is None:
                raise Conflict(f"the session is {live.status}: it has no pending proposal")
            return live.proposal

    def snapshot(self, session_id: str) -> Snapshot:
        """The session as of now, for a new event stream or a page."""
        live = self._live(session_id)
        if live is None:  # an ended session: straight from the log
            info = self.store.get_session(session_id)
            history = self.store.steps(session_id, start=max(0, info.step_count - self.history_steps))
            return Snapshot(0, info, None, history, self._now())
        with live.lock:
            self.admission.touch(live.id)
            self._expire(live)
            proposal = live.proposal if live.status is Status.RUNNING else None
            return Snapshot(live.seq, live.info, proposal, list(live.history), self._now())

    def history(self, session_id: str) -> list[StepRecord]:
        """Every executed step of a session, from the log."""
        return self.store.steps(session_id)

    # == changes ==================================================================================

    def create(self, spec: SessionSpec, *, owner: str | None = None) -> SessionInfo:
        """Create a session (``owner``: who), make its first proposal and start its countdown."""
        with self.admission.lock:  # the limits are checked and the session created as one step
            self.admission.check(self.store, owner)
            try:
                info, interaction = start_session(self.store, spec, shelf=self.shelf, owner=owner)
            except StorageUnavailable:
                raise  # not the request's fault: 503, try again
            except (InvalidSpec, StoreError) as exc:  # e.g. a missing or unfit pretrained model
                raise InvalidRequest(str(exc)) from None
            setbacks = self.store.setbacks(prior_sessions(self.store, info))
            live = LiveSession(info, interaction, (), self.history_steps, setbacks=setbacks)
            with live.lock:
                self.admission.touch(live.id)
                self._propose(live, live.make_proposal(self._now()))
                self.registry.add(live)
        return live.info

    def decide(
        self,
        session_id: str,
        proposal_id: str,
        action: str | int | None,
        *,
        response_time_ms: float | None = None,
        decided_by: str | None = None,
    ) -> Outcome:
        """Apply a supervisor's decision to a proposal (``None`` or the proposed action accepts)."""
        try:
            requested = None if action is None else Action.parse(action)
        except ValueError as exc:
            raise InvalidRequest(str(exc)) from None
        live = self._require(session_id)
        live.check_answer(requested)
        with live.lock:
            self.admission.touch(live.id)
            self._expire(live)
            repeated = live.repeat(proposal_id, requested) or self._repeat_from_log(
                live, proposal_id, requested
            )
            if repeated is not None:
                return repeated
            pending = live.check_pending(proposal_id)
            now = self._now()
            answer = pending.action if requested is None else requested
            if response_time_ms is None:
                response_time_ms = max(0.0, (now - pending.proposed_at).total_seconds() * 1000)
            decision = Decision(None if answer is None else int(answer), response_time_ms)
            return self._execute(live, decision, now, decided_by)

    def exclude(self, session_id: str, step: int, reason: str) -> Exclusion:
        """Take back what the learner learnt from a run step (the action ran; that stays). Idempotent.

        Stored first; then the live learner forgets it before its next decision (the ``sparc``
        learner; ``docs/supervision.md`` says what the others can forget). An ended session's
        exclusion is stored for exports and retraining only.
        """
        reason = reason.strip() if isinstance(reason, str) else ""
        if not 0 < len(reason) <= REASON_MAX:
            raise InvalidRequest(f"reason must be 1 to {REASON_MAX} characters of text, got {reason!r}")
        live = self._live(session_id)
        if live is None:
            info = self.store.get_session(session_id)
            record, _ = self.store.exclude_step(
                session_id, step, reason=reason, before_step=info.step_count, at=self._now()
            )
            return Exclusion(record, False)
        with live.lock:
            self._expire(live)
            try:
                record, changed = self.store.exclude_step(
                    session_id, step, reason=reason, before_step=live.interaction.step_index, at=self._now()
                )
            except StepNotRun as exc:
                raise Conflict(str(exc)) from None
            exclusion = live.excluded(record, changed)
            if changed:
                self._publish(live, "exclusion", (record, live.info))
            return exclusion

    def expire_due(self) -> int:
        """Apply every time-out that is due now (the timer does this; tests call it by hand)."""
        expired = 0
        for live in self.registry.all():
            if live.due(self._now()):
                with live.lock:
                    expired += self._expire(live)
        return expired

    def pause(self, session_id: str) -> SessionInfo:
        """Stop the countdown; the proposal stays pending without a deadline (idempotent)."""
        return self._set_status(session_id, Status.PAUSED)

    def resume(self, session_id: str) -> SessionInfo:
        """Restart the countdown of a paused session with a fresh deadline (idempotent)."""
        return self._set_status(session_id, Status.RUNNING)

    def end(self, session_id: str) -> SessionInfo:
        """End a session: no more proposals (idempotent)."""
        live = self._live(session_id)
        if live is None:
            info = self.store.get_session(session_id)
            return info if info.status is Status.ENDED else self.store.set_status(session_id, Status.ENDED)
        with live.lock:
            self._expire(live)
            info = self._set_status_locked(live, Status.ENDED)
        self.registry.evict(live)
        return info

    # == under the session's lock =================================================================

    def _set_status(self, session_id: str, status: Status) -> SessionInfo:
        live = self._require(session_id)
        if status is Status.RUNNING and live.status is Status.PAUSED:
            with self.admission.lock:
                self.admission.check(self.store, live.info.owner)
                with live.lock:
                    self.admission.touch(live.id)
                    return self._set_status_locked(live, status)
        with live.lock:
            self.admission.touch(live.id)
            if status is Status.PAUSED:
                self._expire(live)
            return self._set_status_locked(live, status)

    def _set_status_locked(self, live: LiveSession, status: Status) -> SessionInfo:
        if live.status is status:
            return live.info
        if live.status is Status.ENDED:
            raise Conflict(
                f"the session has ended: it cannot be {'paused' if status is Status.PAUSED else 'resumed'}"
            )
        now = self._now()
        pending: PendingProposal | None = None
        if status is Status.PAUSED and live.proposal is not None:
            pending = replace(live.proposal, deadline=None)
        elif status is Status.RUNNING:
            pending = live.restarted(now)
        if status is Status.RUNNING:
            live.guard.resumed()
        live.info = self.store.set_status(live.id, status, pending=pending)
        live.proposal = pending
        self._publish(live, "status", live.info)
        if status is Status.RUNNING and pending is not None:
            self._publish(live, "proposal", pending)
            self._schedule(live.id, pending)
        return live.info

    def _propose(self, live: LiveSession, proposal: PendingProposal) -> None:
        """Keep a proposal made outside a decision (create, reload): commit, then show."""
        live.info = self.store.set_pending(live.id, proposal)
        live.proposal = proposal
        self._publish(live, "proposal", proposal)
        self._schedule(live.id, proposal)

    def _execute(
        self, live: LiveSession, answer: Decision, decided_at: datetime, decided_by: str | None = None
    ) -> Outcome:
        record, next_proposal = live.execute(answer, decided_at, decided_by)
        try:
            # The step and the proposal that follows it (id and deadline) are one transaction.
            info = self.store.append_step(live.id, record, next_pending=next_proposal, known=live.stored)
        except Exception:
            # The interaction has moved on without the commit: rebuild it from the log next time.
            self.registry.evict(live)
            raise
        outcome = live.committed(record, next_proposal, info)
        # Only now, after the commit, is anything about the step shown.
        # The session with the guard's figures is built for a stream that follows it, and only then:
        # an event is for the streams there are (a later one starts from a snapshot; events.py).
        self._publish(live, "step", (record, live.info if self.broker.subscribers(live.id) else live.stored))
        self._publish(live, "proposal", next_proposal)
        self._schedule(live.id, next_proposal)
        self.settler.later(live)  # what the learner owes, after the response, when the workers are idle
        return outcome

    def _expire(self, live: LiveSession) -> int:
        """Run the pending proposal if its deadline passed; returns how many steps ran (0 or 1)."""
        if not live.due(self._now()):
            return 0
        if self.admission.unwatched(live.id, self.broker.subscribers(live.id)):
            # Nobody is there to see it: pause instead of running steps nobody supervises.
            self._set_status_locked(live, Status.PAUSED)
            return 0
        assert live.proposal is not None and live.proposal.deadline is not None
        outcome = self._execute(live, Decision(None, None), decided_at=live.proposal.deadline)
        if live.guard.should_pause() and live.stored.spec.condition is Condition.SUPERVISED:
            # Nobody seems to be supervising: the proposal after the time-outs waits, paused.
            live.guard.pausing(outcome.step.step)
            self._set_status_locked(live, Status.PAUSED)
        return 1

    def _repeat_from_log(
        self, live: LiveSession, proposal_id: str, requested: Action | None
    ) -> Outcome | None:
        """A decision older than the in-memory window, judged from the log."""
        step = step_of(live.id, proposal_id)
        if step is None or step >= live.interaction.step_index:
            return None
        records = self.store.steps(live.id, start=step)
        if not records:
            return None
        nxt = live.proposal if step + 1 == live.interaction.step_index else None
        return judge_repeat(Outcome(records[0], nxt), requested)

    def _publish(self, live: LiveSession, kind: EventKind, data: Any) -> None:
        # Under the session's lock, after the commit: streams see events in commit order.
        self.broker.publish(Event(live.id, live.next_seq(), kind, data))

    def _schedule(self, session_id: str, proposal: PendingProposal) -> None:
        if proposal.deadline is not None:
            self._timer.schedule(proposal.deadline.timestamp(), session_id)

    # == loading ==================================================================================

    def _require(self, session_id: str) -> LiveSession:
        live = self._live(session_id)
        if live is None:
            info = self.store.get_session(session_id)  # raises SessionNotFound
            raise Conflict(f"the session is {info.status}")
        return live

    def _live(self, session_id: str) -> LiveSession | None:
        """The session in memory, loaded from its log if needed; ``None`` if it has ended."""
        return self.registry.get_or_load(session_id, self._load)

    def _load(self, session_id: str) -> LiveSession | None:
        """Rebuild a session from its log after a restart (or an eviction)."""
        rebuilt = rebuild(self.store, session_id, self._now(), self.history_steps)
        if rebuilt is None:
            return None
        live, fresh = rebuilt
        assert live.proposal is not None
        with live.lock:
            if fresh:
                self._propose(live, live.proposal)
            elif live.status is Status.RUNNING:
                self._schedule(live.id, live.proposal)
        self.settler.later(live)
        return live

    def _warm(self, session_id: str) -> None:
        try:
            self._live(session_id)
        except Exception:  # a broken session must not stop the others from loading
            log.exception("could not resume session %s", session_id)

    def _on_due(self, session_id: str) -> None:
        with contextlib.suppress(RuntimeError):  # the executor is shutting down
            self.submit(self._expire_one, session_id)

    def _expire_one(self, session_id: str) -> None:
        try:
            live = self.registry.get(session_id)
            if live is not None:
                with live.lock:
                    self._expire(live)
        except Exception:
            log.exception("time-out of session %s failed", session_id)

    def _now(self) -> datetime:
        return datetime.fromtimestamp(self.clock.now(), UTC)
