"""The live sessions' facade: what the routes call. Commit first, then tell the session, then publish.

One path for everything that touches a session in memory (:meth:`LiveService._session`): load it
from its log if needed (:mod:`app.live.loading`), take its lock, and only then look at it or
change it. Under the lock a call asks the session's state machine (:mod:`app.live.session`) what
to do, commits that through the store's one writer thread, hands the committed result back to the
session, and only then publishes events. The lock is a session's one owner at a time: a decision
(the page's form, a script's JSON, both through :meth:`decide`), a time-out, a pause, a read.

Decisions and time-outs run on the live workers (:meth:`submit`; the web layer awaits them there,
the deadline timer hands its time-outs to them); the other calls run in the caller's thread.
Expiry runs from the deadline timer only: reads (:meth:`get`, :meth:`proposal`,
:meth:`snapshot`, :meth:`list_sessions`) never run a step, commit or publish (loading a session
not in memory stores a fresh countdown when its deadline passed while the server was down, and
runs no step), and a decision that comes after the deadline is :class:`~app.live.errors.TooLate`
whether or not the timer has run yet.

What a server adds (limits, the idle pause, the attention guard's pause, studies, leases) comes in
as :mod:`policies <app.live.policies>`, whose hooks this class calls at fixed points.

Everything here blocks: call it from worker threads, never from the event loop.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from datetime import UTC, datetime
from typing import Any, ParamSpec, TypeVar

from app.config import DECISION_WORKERS
from app.domain import Action, Decision, SessionSpec, Status, StepInput
from app.engine import StepRecord
from app.live.broker import Broker, Event, EventKind
from app.live.clock import Clock, SystemClock
from app.live.errors import Conflict, InvalidRequest, NotOwner
from app.live.loading import rebuild
from app.live.policies import AttentionPause, Policy
from app.live.presence import Presence
from app.live.registry import Registry
from app.live.session import Exclusion, LiveSession, Outcome, PendingProposal, judge_repeat, step_of
from app.live.snapshot import Snapshot
from app.live.timer import DeadlineTimer
from app.sessions.build import prior_sessions, start_session
from app.sessions.coaching import expert_action
from app.sessions.model_files import ModelShelf
from app.store import InvalidSpec, SessionInfo, StepNotRun, StorageUnavailable, Store, StoreError

log = logging.getLogger(__name__)
T = TypeVar("T")
P = ParamSpec("P")

#: The longest reason an exclusion may give.
REASON_MAX = 500


class LiveService:
    """All live sessions of one process; thread-safe.

    ``policies``: the rules this server adds (:mod:`app.live.policies`); by default the attention
    guard's pause only, which every session's settings ask for.
    """

    def __init__(
        self,
        store: Store,
        broker: Broker | None = None,
        *,
        clock: Clock | None = None,
        history_steps: int = 400,
        workers: int = DECISION_WORKERS,
        shelf: ModelShelf | None = None,
        policies: Sequence[Policy] = (AttentionPause(),),
        presence: Presence | None = None,
    ) -> None:
        self.store = store
        self.presence = presence or Presence()
        """Which pages and clients are there (:mod:`app.live.presence`): each step records whether a
        page watched it; the :class:`~app.live.presence.Unattended` policy asks it at a deadline."""
        self.shelf = shelf  # the models folder sessions choose a pretrained model from by name
        self.broker = broker or Broker()
        self.clock: Clock = clock or SystemClock()
        self.history_steps = history_steps
        self.policies = tuple(policies)
        self.registry = Registry()
        self._executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sparc-live")
        self._timer = DeadlineTimer(self.clock, self._on_due)
        self._starting = threading.Lock()
        """Held while a session is created or resumed, so that two starts cannot both pass the limits."""

    # == lifecycle ================================================================================

    def start(self) -> None:
        """Start the deadline timer and the policies, reload the running sessions (in the background)."""
        self._timer.start()
        for policy in self.policies:
            policy.start(self)
        for info in self.store.list_sessions(status=Status.RUNNING):
            self.submit(self._warm, info.id)

    def submit(self, fn: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> Future[T]:
        """Run ``fn`` on one of the live workers, where decisions and time-outs run."""
        return self._executor.submit(fn, *args, **kwargs)

    def stop(self) -> None:
        """Stop the timer, the workers and the policies, close every event stream."""
        self._timer.stop()
        self._executor.shutdown(wait=True, cancel_futures=True)
        for policy in self.policies:
            policy.stop()
        self.broker.close()

    # == reads: no step, no commit, no event ======================================================

    def get(self, session_id: str) -> SessionInfo:
        """A session's current record."""
        with self._locked(session_id) as live:
            return self.store.get_session(session_id) if live is None else live.info

    def owner(self, session_id: str) -> str | None:
        """Who created the session (from memory if it is live); :class:`SessionNotFound` if none."""
        live = self.registry.get(session_id)
        return live.owner if live is not None else self.store.get_session(session_id).owner

    def list_sessions(
        self, *, owner: str | None = None, limit: int | None = None, offset: int = 0, **filters: Any
    ) -> list[SessionInfo]:
        """Sessions (of ``owner``), oldest first, a page of them, as stored (and, for a live one,
        with its attention figures)."""
        found = self.store.list_sessions(owner=owner, limit=limit, offset=offset, **filters)
        return [self._attended(info) for info in found]

    def _attended(self, info: SessionInfo) -> SessionInfo:
        with self._locked(info.id, load=False, asked=False) as live:
            return info if live is None else replace(info, attention=live.info.attention)

    def proposal(self, session_id: str) -> PendingProposal:
        """The pending proposal; :class:`Conflict` when the session is paused or ended."""
        with self._session(session_id) as live:
            if live.status is not Status.RUNNING or live.proposal is None:
                raise Conflict(f"the session is {live.status}: it has no pending proposal")
            return live.proposal

    def snapshot(self, session_id: str) -> Snapshot:
        """The session as of now, for a new event stream or a page."""
        with self._locked(session_id) as live:
            if live is None:  # an ended session: straight from the log
                info = self.store.get_session(session_id)
                start = max(0, info.step_count - self.history_steps)
                return Snapshot(0, info, None, self.store.steps(session_id, start=start), self._now())
            proposal = live.proposal if live.status is Status.RUNNING else None
            return Snapshot(live.seq, live.info, proposal, list(live.history), self._now())

    def history(self, session_id: str) -> list[StepRecord]:
        """Every executed step of a session, from the log."""
        return self.store.steps(session_id)

    # == changes ==================================================================================

    def create(self, spec: SessionSpec, *, owner: str | None = None) -> SessionInfo:
        """Create a session (``owner``: who), make its first proposal and start its countdown."""
        with self._starting:  # the limits are checked and the session created as one step
            for policy in self.policies:
                policy.may_start(owner)
            try:
                info, interaction = start_session(self.store, spec, shelf=self.shelf, owner=owner)
            except StorageUnavailable:
                raise  # not the request's fault: 503, try again
            except (InvalidSpec, StoreError) as exc:  # e.g. a missing or unfit pretrained model
                raise InvalidRequest(str(exc)) from None
            try:
                for policy in self.policies:
                    policy.take(info.id)
            except NotOwner:  # another process loaded it in the moment between: it drives it
                return info
            setbacks = self.store.setbacks(prior_sessions(self.store, info))
            live = LiveSession(info, interaction, (), self.history_steps, setbacks=setbacks)
            # Nobody else can reach it before it is in the registry: no lock needed until then.
            self._seen(live.id)
            first = live.make_proposal(self._now())
            self.presence.started(live.id, first.proposal_id)  # whoever created it is there for it
            self._propose(live, first)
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
        input: StepInput = StepInput.API,
    ) -> Outcome:
        """Apply a supervisor's decision to a proposal (``None`` or the proposed action accepts).

        The one decision path, whoever asks (the live page, a script, the CLI's client): the
        web layer runs it on a live worker (:meth:`submit`). ``input``: how it reached the server
        (the page says ``key`` or ``pointer``; a script's request is ``api``)."""
        try:
            requested = None if action is None else Action.parse(action)
        except ValueError as exc:
            raise InvalidRequest(str(exc)) from None
        with self._session(session_id, change=True) as live:
            live.check_answer(requested)
            repeated = live.repeat(proposal_id, requested) or self._repeat_from_log(
                live, proposal_id, requested
            )
            if repeated is not None:
                return repeated
            now = self._now()
            pending = live.check_pending(proposal_id, now)  # TooLate past the deadline
            answer = pending.action if requested is None else requested
            if response_time_ms is None:  # from when a page drew it, else from when it was made
                response_time_ms = max(0.0, (now - pending.counting_from).total_seconds() * 1000)
            decision = Decision(None if answer is None else int(answer), response_time_ms)
            return self._execute(live, decision, now, decided_by, input=input)

    def shown(self, session_id: str, proposal_id: str) -> PendingProposal | None:
        """A page drew the proposal: its countdown starts again now, the first time only (the
        deadline rules: a report after it, or about another proposal, changes nothing).

        The restarted countdown is committed with the session's pending proposal, then published."""
        with self._session(session_id, change=True) as live:
            restarted = live.shown(proposal_id, self._now())
            if restarted is None:
                return None
            live.info = self.store.set_pending(live.id, restarted)
            live.proposal = restarted
            self._publish(live, "proposal", restarted)
            self._schedule(live.id, restarted)
            return restarted

    def exclude(self, session_id: str, step: int, reason: str) -> Exclusion:
        """Take back what the learner learnt from a run step (the action ran; that stays). Idempotent.

        Stored first; then the live learner forgets it before its next decision (the ``sparc``
        learner; ``docs/supervision.md`` says what the others can forget). An ended session's
        exclusion is stored for exports and retraining only.
        """
        reason = reason.strip() if isinstance(reason, str) else ""
        if not 0 < len(reason) <= REASON_MAX:
            raise InvalidRequest(f"reason must be 1 to {REASON_MAX} characters of text, got {reason!r}")
        with self._locked(session_id, change=True) as live:
            if live is None:
                info = self.store.get_session(session_id)
                record, _ = self.store.exclude_step(
                    session_id, step, reason=reason, before_step=info.step_count, at=self._now()
                )
                return Exclusion(record, False)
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

    def pause(self, session_id: str) -> SessionInfo:
        """Stop the countdown; the proposal stays pending without a deadline (idempotent)."""
        with self._session(session_id, change=True) as live:
            return self._change_status(live, Status.PAUSED)

    def resume(self, session_id: str) -> SessionInfo:
        """Restart the countdown of a paused session with a fresh deadline (idempotent)."""
        with self._starting, self._session(session_id, change=True) as live:
            if live.status is Status.PAUSED:
                for policy in self.policies:
                    policy.may_start(live.owner)
            info = self._change_status(live, Status.RUNNING)
            if live.proposal is not None:  # whoever resumed it is there for the proposal it shows
                self.presence.started(live.id, live.proposal.proposal_id)
            return info

    def end(self, session_id: str) -> SessionInfo:
        """End a session: no more proposals (idempotent)."""
        with self._locked(session_id, change=True) as live:
            if live is not None:
                return self._change_status(live, Status.ENDED)
        info = self.store.get_session(session_id)
        if info.status is not Status.ENDED:
            info = self.store.set_status(session_id, Status.ENDED)
        for policy in self.policies:
            policy.dropped(session_id)
        return info

    def expire_due(self) -> int:
        """Run every time-out that is due now, in this thread; how many ran (the timer does this
        on the live workers, session by session; tests call it by hand)."""
        now = self._now()
        return sum(self._time_out(live.id) for live in self.registry.all() if live.due(now))

    def forget(self, session_id: str) -> None:
        """Drop a session from memory (its next use rebuilds it from the log; leases: another
        process took it over)."""
        live = self.registry.get(session_id)
        if live is not None:
            self.registry.evict(live)

    # == the one way to a session =================================================================

    @contextlib.contextmanager
    def _locked(
        self, session_id: str, *, change: bool = False, load: bool = True, asked: bool = True
    ) -> Iterator[LiveSession | None]:
        """The session in memory, its lock held, the policies told; ``None`` if it is not live.

        Every call that looks at or changes a session in memory comes through here, and this is
        the only place that takes a session's lock. ``load``: rebuild it from its log if it is not
        in memory (``None`` then means it has ended); ``asked``: someone asked about it (not the
        timer, not a listing); ``change``: the policies may refuse (``check``).
        """
        while True:
            live = self._live(session_id) if load else self.registry.get(session_id)
            if live is None:
                yield None
                return
            with live.lock:
                if self.registry.get(session_id) is not live:
                    continue  # dropped while this call waited for the lock (ended, or a failed commit)
                if asked:
                    self._seen(session_id)
                if change:
                    for policy in self.policies:
                        policy.check(session_id)
                yield live
                return

    @contextlib.contextmanager
    def _session(self, session_id: str, *, change: bool = False) -> Iterator[LiveSession]:
        """:meth:`_locked` for a session that must be live: :class:`Conflict` when it has ended."""
        with self._locked(session_id, change=change) as live:
            if live is None:
                info = self.store.get_session(session_id)  # raises SessionNotFound
                raise Conflict(f"the session is {info.status}")
            yield live

    def _live(self, session_id: str) -> LiveSession | None:
        """The session in memory, loaded from its log if needed; ``None`` if it has ended."""
        return self.registry.get_or_load(session_id, self._load)

    def _load(self, session_id: str) -> LiveSession | None:
        """Rebuild a session from its log after a restart (or an eviction)."""
        for policy in self.policies:
            policy.take(session_id)  # before the rebuild: nobody else drives it meanwhile
        rebuilt = rebuild(self.store, session_id, self._now(), self.history_steps)
        if rebuilt is None:  # it has ended: nobody drives it
            for policy in self.policies:
                policy.dropped(session_id)
            return None
        live, fresh = rebuilt
        assert live.proposal is not None
        # Not in the registry yet (it keeps this session's other callers waiting): no lock needed.
        if fresh:
            self._propose(live, live.proposal)
        elif live.status is Status.RUNNING:
            self._schedule(live.id, live.proposal)
        return live

    def _warm(self, session_id: str) -> None:
        try:
            self._live(session_id)
        except NotOwner:
            pass  # another process drives it
        except Exception:  # a broken session must not stop the others from loading
            log.exception("could not resume session %s", session_id)

    # == under the session's lock =================================================================

    def _change_status(self, live: LiveSession, status: Status) -> SessionInfo:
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
        live.info = self.store.set_status(live.id, status, pending=pending)
        live.proposal = pending
        self._publish(live, "status", live.info)
        if status is Status.RUNNING and pending is not None:
            self._publish(live, "proposal", pending)
            self._schedule(live.id, pending)
        if status is Status.ENDED:
            self.registry.evict(live)
            for policy in self.policies:
                policy.dropped(live.id)
        return live.info

    def _propose(self, live: LiveSession, proposal: PendingProposal) -> None:
        """Keep a proposal made outside a decision (create, reload): commit, then show."""
        live.info = self.store.set_pending(live.id, proposal)
        live.proposal = proposal
        self._publish(live, "proposal", proposal)
        self._schedule(live.id, proposal)

    def _execute(
        self,
        live: LiveSession,
        answer: Decision,
        decided_at: datetime,
        decided_by: str | None = None,
        *,
        input: StepInput,
    ) -> Outcome:
        """The step, its commit, its events, then what the policies make of it."""
        watched = self.presence.watched(live.id)
        record, next_proposal = live.execute(answer, decided_at, decided_by, input=input, watched=watched)
        try:
            # The step and the proposal that follows it (id and deadline) are one transaction.
            expert = expert_action(record.state, live.info.spec)
            info = self.store.append_step(
                live.id, record, expert=expert, next_pending=next_proposal, known=live.stored
            )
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
        then = {policy.after_step(live, record) for policy in self.policies}
        if Status.ENDED in then:
            self._change_status(live, Status.ENDED)
            return replace(outcome, next_proposal=None)
        if Status.PAUSED in then:
            self._change_status(live, Status.PAUSED)
            return replace(outcome, next_proposal=live.proposal)
        return outcome

    def _time_out(self, session_id: str) -> int:
        """Run the pending proposal if its deadline passed; how many steps ran (0 or 1)."""
        with self._locked(session_id, change=True, load=False, asked=False) as live:
            if live is None or not live.due(self._now()):
                return 0  # decided, paused or ended meanwhile: a stale deadline does nothing
            if not all(policy.at_deadline(live) for policy in self.policies):
                self._change_status(live, Status.PAUSED)  # nobody is there to see it run
                return 0
            assert live.proposal is not None and live.proposal.deadline is not None
            self._execute(live, Decision(None, None), live.proposal.deadline, input=StepInput.TIMER)
            return 1

    def _on_due(self, session_id: str) -> None:
        # On the timer's thread: the time-out itself runs on a live worker.
        with contextlib.suppress(RuntimeError):  # the executor is shutting down
            self.submit(self._timed_out, session_id)

    def _timed_out(self, session_id: str) -> None:
        try:
            self._time_out(session_id)
        except NotOwner:
            self.forget(session_id)  # another process drives it now
        except Exception:
            log.exception("time-out of session %s failed", session_id)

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

    def _seen(self, session_id: str) -> None:
        for policy in self.policies:
            policy.seen(session_id)

    def _now(self) -> datetime:
        return datetime.fromtimestamp(self.clock.now(), UTC)
