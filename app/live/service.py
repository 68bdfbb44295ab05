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
from datetime import UTC, datetime, timedelta
from typing import Any, ParamSpec, TypeVar

from app.config import DECISION_WORKERS
from app.domain import (
    STATE_NAMES,
    Action,
    Decision,
    NoticeKind,
    ObservedBy,
    RobotStatus,
    SessionSpec,
    Status,
    StepInput,
)
from app.engine import StepRecord
from app.live.broker import Broker, Event, EventKind
from app.live.clock import Clock, SystemClock
from app.live.errors import Conflict, InvalidRequest, NotOwner
from app.live.loading import rebuild
from app.live.policies import AttentionPause, Policy
from app.live.presence import Presence
from app.live.registry import Registry
from app.live.robots import Robots, RobotUnreachable
from app.live.session import (
    Exclusion,
    LiveSession,
    Outcome,
    PendingProposal,
    Performing,
    judge_repeat,
    step_of,
)
from app.live.snapshot import Snapshot
from app.live.timer import DeadlineTimer
from app.robot.mqtt import Incoming
from app.sessions.build import prior_sessions, start_session
from app.sessions.coaching import expert_action
from app.sessions.model_files import ModelShelf
from app.store import (
    InvalidSpec,
    Observation,
    SessionInfo,
    SessionNotFound,
    StepNotRun,
    StorageUnavailable,
    Store,
    StoreError,
)

log = logging.getLogger(__name__)
T = TypeVar("T")
P = ParamSpec("P")

#: The longest reason an exclusion may give (and the longest detail of a robot's failure kept).
REASON_MAX = 500
#: The longest name of who coded an observation.
CODER_MAX = 64


def observed_state(state: Sequence[float] | dict[str, Any]) -> tuple[float, float, float]:
    """An observation's (performance, engagement, motivation), each a number in [0, 1];
    :class:`InvalidRequest` names what is wrong."""
    if isinstance(state, dict):
        unknown = sorted(set(state) - set(STATE_NAMES))
        missing = [name for name in STATE_NAMES if name not in state]
        if unknown or missing:
            parts = ([f"unknown {', '.join(unknown)}"] if unknown else []) + (
                [f"missing {', '.join(missing)}"] if missing else []
            )
            raise InvalidRequest(f"an observation has {', '.join(STATE_NAMES)}: {'; '.join(parts)}")
        values = [state[name] for name in STATE_NAMES]
    else:
        values = list(state)
        if len(values) != len(STATE_NAMES):
            raise InvalidRequest(f"an observation has {len(STATE_NAMES)} values, got {len(values)}")
    for name, value in zip(STATE_NAMES, values, strict=True):
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if not number or not 0.0 <= float(value) <= 1.0:
            raise InvalidRequest(f"{name} must be a number in [0, 1], got {value!r}")
    return (float(values[0]), float(values[1]), float(values[2]))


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
        robots: Robots | None = None,
    ) -> None:
        self.store = store
        self.robots = robots or Robots(on_message=self._from_robot, on_connection=self._broker_changed)
        """Where actions go and what robots and sensors send back (:mod:`app.live.robots`)."""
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
        self.robots.close()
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

    def observers(self, session_id: str) -> tuple[str, ...]:
        """Who the session was given to, to code its child (from memory if it is live)."""
        live = self.registry.get(session_id)
        return live.stored.observers if live is not None else self.store.get_session(session_id).observers

    def give_to_observers(self, session_id: str, usernames: Sequence[str]) -> SessionInfo:
        """Give the session to these people to code its child on the observer page (replacing
        whom it was given to); :class:`InvalidRequest` names someone who is not here."""
        with self._locked(session_id) as live:
            try:
                info = self.store.set_observers(session_id, usernames)
            except (StorageUnavailable, SessionNotFound):
                raise
            except StoreError as exc:
                raise InvalidRequest(str(exc)) from None
            if live is None:
                return info
            live.info = replace(live.stored, observers=info.observers)
            self._publish(live, "status", live.info)
            return live.info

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
            return Snapshot(
                live.seq,
                live.info,
                proposal,
                list(live.history),
                self._now(),
                performing=live.performing,
                latest=live.latest,
            )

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
            self.robots.follow(live.id, spec.robot)
            if live.can_propose:  # an observed child waits for its first observation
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
                out = live.performing
                robot = live.stored.spec.robot
                if out is not None and not out.done and not self.robots.reachable(robot):
                    raise Conflict(
                        f"the robot cannot be reached (the broker at {robot.broker} is not connected): "
                        f"the action of step {out.step} is still to be sent, so the session stays paused"
                    )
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
        """Run every time-out that is due now, in this thread; how many steps ran (the timer does
        this on the live workers, session by session; tests call it by hand). A robot's overdue
        answer and an observed child's settle time are due here too (they run no step)."""
        now = self._now()
        due = [live.id for live in self.registry.all() if live.due(now) or live.world_due(now)]
        return sum(self._time_out(session_id) for session_id in due)

    def forget(self, session_id: str) -> None:
        """Drop a session from memory (its next use rebuilds it from the log; leases: another
        process took it over)."""
        live = self.registry.get(session_id)
        if live is not None:
            self.registry.evict(live)

    # == the world: observations, the robot, the emergency stop ===================================

    def observe(
        self,
        session_id: str,
        state: Sequence[float] | dict[str, Any],
        *,
        source: ObservedBy,
        coder: str | None = None,
    ) -> Observation:
        """Keep an observation of an observed child (stored first): the next proposal is made on
        the latest; the first one after a step's action is done is that step's state after.

        ``state``: (performance, engagement, motivation) or a dict of them, each in [0, 1];
        :class:`InvalidRequest` otherwise, :class:`Conflict` for a simulated child or an ended
        session; nothing is stored then."""
        values = observed_state(state)
        if coder is not None and not (isinstance(coder, str) and 0 < len(coder.strip()) <= CODER_MAX):
            raise InvalidRequest(f"coder must be 1 to {CODER_MAX} characters of text, got {coder!r}")
        with self._session(session_id, change=True) as live:
            if not live.stored.spec.observed:
                raise Conflict("the session's child is simulated: it takes no observations")
            observation = Observation(self._now(), values, ObservedBy(source), coder and coder.strip())
            self.store.add_observation(live.id, observation)
            live.latest = observation
            self._publish(live, "observation", observation)
            out = live.performing
            if out is not None and out.done_at is not None and out.done_at <= observation.at:
                self._finish(live, state_after=observation.state, status=out.robot_status, at=out.done_at)
            elif live.proposal is None and out is None and live.status is Status.RUNNING:
                live.observe_latest()  # the first observation: the session's first proposal
                # Whoever coded the child is not the supervisor: the proposal is attended only if
                # a page, a stream or a client is there for it (app.live.presence).
                self._propose(live, live.make_proposal(self._now()))
            return observation

    def robot_answered(
        self, session_id: str, step: int, status: RobotStatus | str, detail: str | None = None
    ) -> Performing:
        """The robot (or the operator) answers the action of ``step``: ``done`` or ``failed``.

        :class:`Conflict` when ``step`` is not the action out now (a late, repeated or foreign
        answer: the MQTT side logs it and moves on); a failure pauses the session and says so."""
        try:
            answer = RobotStatus.parse(status, what="robot answer")
        except ValueError as exc:
            raise InvalidRequest(str(exc)) from None
        if answer not in (RobotStatus.DONE, RobotStatus.FAILED):
            raise InvalidRequest(f"a robot answers done or failed, not {answer}")
        if detail is not None and not isinstance(detail, str):
            raise InvalidRequest(f"detail must be text, got {type(detail).__name__}")
        with self._session(session_id, change=True) as live:
            out = live.performing
            if out is None or out.step != step or out.done:
                now_out = (
                    "none" if out is None else f"step {out.step}'s" + (" (answered)" if out.done else "")
                )
                raise Conflict(f"step {step} is not the action the robot is performing (that is {now_out})")
            now = self._now()
            detail = None if detail is None else detail.strip()[:REASON_MAX] or None
            if answer is RobotStatus.FAILED:
                words = f": {detail}" if detail else ""
                live.guard.say(
                    NoticeKind.ROBOT,
                    step,
                    f"The robot could not perform {out.action.label} (step {step}){words}. "
                    "The session paused: check the robot, then resume.",
                )
                self._pause_for_world(live)
                latest = live.latest.state if live.latest is not None else None
                self._finish(live, state_after=latest, status=answer, at=now)
                return replace(out, done_at=now, robot_status=answer, detail=detail)
            done = replace(out, done_at=now, robot_status=answer, answer_by=None)
            if not live.stored.spec.observed:
                self._finish(live, state_after=None, status=answer, at=now)
                return done
            live.performing = replace(done, settle_by=now + self._settle(live))
            self._publish(live, "performing", live.performing)
            self._schedule_at(live.id, live.performing.settle_by)
            return live.performing

    def emergency_stop(self, session_id: str, *, by: str | None = None) -> SessionInfo:
        """Tell the robot to stop now, pause the session, and say so on every page of it.

        The action in progress (if any) is recorded as ``stopped``. Works whatever the session is
        doing; an ended session is a :class:`Conflict`."""
        with self._session(session_id, change=True) as live:
            now = self._now()
            told = self.robots.stop(live.id, live.stored.spec.robot, by=by)
            out = live.performing
            step = live.interaction.step_index if out is None else out.step
            robot = "the robot was told to stop" if told else "the robot could NOT be told (check it by hand)"
            live.guard.say(
                NoticeKind.STOPPED,
                step,
                f"Emergency stop by {by or 'someone'} at {now:%H:%M:%S}: {robot} and the session "
                "paused. Resume when it is safe.",
            )
            self._pause_for_world(live)
            if out is not None and not out.done:
                latest = live.latest.state if live.latest is not None else None
                self._finish(live, state_after=latest, status=RobotStatus.STOPPED, at=now)
            return live.info

    def _perform(self, live: LiveSession, record: StepRecord) -> None:
        """The committed step's action goes out: to the robot, the operator, or (no robot) straight on."""
        now = self._now()
        assert record.proposal_id is not None
        out = Performing(record.step, record.proposal_id, record.executed_action, now, delivered=False)
        if not live.stored.spec.robot.answers:  # an observed child, no robot: watch what it does
            live.performing = replace(out, delivered=True, done_at=now, settle_by=now + self._settle(live))
            self._publish(live, "performing", live.performing)
            self._schedule_at(live.id, live.performing.settle_by)
            return
        live.performing = out
        self._deliver(live)

    def _deliver(self, live: LiveSession) -> None:
        """Send the action out now (again, after a pause: the robot performs a step once);
        the session pauses and says so when the robot cannot be reached."""
        out = live.performing
        assert out is not None and not out.done
        robot = live.stored.spec.robot
        try:
            self.robots.deliver(live.id, robot, out)
        except RobotUnreachable as exc:
            live.performing = replace(out, delivered=False, answer_by=None)
            live.guard.say(
                NoticeKind.ROBOT,
                out.step,
                f"The action of step {out.step} ({out.action.label}) could not be sent to the robot: "
                f"{exc}. Nothing runs until it is; resume when the robot can be reached.",
            )
            self._publish(live, "performing", live.performing)
            self._pause_for_world(live)
            return
        now = self._now()
        timeout = timedelta(seconds=robot.robot_timeout_s)
        live.performing = replace(out, delivered=True, sent_at=now, answer_by=now + timeout)
        self._publish(live, "performing", live.performing)
        if live.status is Status.RUNNING:
            self._schedule_at(live.id, live.performing.answer_by)

    def _world_overdue(self, live: LiveSession) -> None:
        """The robot did not answer in time (the session pauses), or an observed child's settle
        time passed with no fresh observation (the latest one is the state after)."""
        out = live.performing
        assert out is not None
        latest = live.latest.state if live.latest is not None else None
        if out.done:
            self._finish(live, state_after=latest, status=out.robot_status, at=out.done_at)
            return
        timeout = live.stored.spec.robot.robot_timeout_s
        live.guard.say(
            NoticeKind.ROBOT,
            out.step,
            f"The robot did not answer the action of step {out.step} ({out.action.label}) within "
            f"{timeout:g} s. The session paused: check the robot, then resume.",
        )
        self._pause_for_world(live)
        self._finish(live, state_after=latest, status=RobotStatus.TIMEOUT, at=None)

    def _pause_for_world(self, live: LiveSession) -> None:
        """Pause (or, paused already, show the notice just said): the world stopped the session."""
        if live.status is Status.RUNNING:
            self._change_status(live, Status.PAUSED)
        elif live.status is Status.PAUSED:  # paused already: its notice is the new one now
            said = live.guard.said
            live.info = self.store.set_status(live.id, Status.PAUSED, pending=live.proposal, notice=said)
            self._publish(live, "status", live.info)

    def _finish(
        self,
        live: LiveSession,
        *,
        state_after: tuple[float, float, float] | None,
        status: RobotStatus | None,
        at: datetime | None,
    ) -> None:
        """The world has answered the last step: store what came back, with the next proposal."""
        out = live.performing
        assert out is not None
        now = self._now()
        spec = live.stored.spec
        try:
            if spec.observed:
                live.observe_latest()
            proposal = live.make_proposal(now) if not spec.observed or live.latest is not None else None
            if proposal is not None and live.status is not Status.RUNNING:
                proposal = replace(proposal, deadline=None)
            record, info = self.store.finish_step(
                live.id,
                out.step,
                state_after=state_after if spec.observed else None,
                robot_status=status,
                robot_done_at=at,
                next_pending=proposal,
            )
        except Exception:
            self.registry.evict(live)  # the interaction moved on without the commit: rebuild it
            raise
        live.finished(record, proposal, info)
        self._publish(live, "performed", (record, live.info))
        if proposal is not None and live.status is Status.RUNNING:
            self._publish(live, "proposal", proposal)
            self._schedule(live.id, proposal)

    def _settle(self, live: LiveSession) -> timedelta:
        return timedelta(seconds=live.stored.spec.settle_s)

    def _from_robot(self, incoming: Incoming) -> None:
        # On the MQTT client's thread: the work runs on a live worker.
        with contextlib.suppress(RuntimeError):  # the executor is shutting down
            self.submit(self._take_from_robot, incoming)

    def _take_from_robot(self, incoming: Incoming) -> None:
        where = f"session {incoming.session_id}: {incoming.kind} message"
        if incoming.error is not None or incoming.payload is None:
            log.warning("%s ignored: %s", where, incoming.error)
            return
        payload = incoming.payload
        try:
            if incoming.kind == "done":
                step = payload.get("step")
                if not isinstance(step, int) or isinstance(step, bool):
                    raise InvalidRequest(f"step must be a whole number, got {step!r}")
                status = payload.get("status")
                if not isinstance(status, str):
                    raise InvalidRequest(f"status must be done or failed, got {status!r}")
                self.robot_answered(incoming.session_id, step, status, payload.get("detail"))
            else:
                coder = payload.get("coder")
                state = {k: v for k, v in payload.items() if k != "coder"}
                self.observe(incoming.session_id, state, source=ObservedBy.MQTT, coder=coder)
        except (Conflict, InvalidRequest, StoreError) as exc:
            log.warning("%s ignored: %s", where, exc)
        except Exception:
            log.exception("%s failed", where)

    def _broker_changed(self, url: str, connected: bool) -> None:
        # On the MQTT client's thread.
        with contextlib.suppress(RuntimeError):
            self.submit(self._take_broker_change, url, connected)

    def _take_broker_change(self, url: str, connected: bool) -> None:
        """The broker went away (every session on it pauses) or came back (they say so)."""
        for live in self.registry.all():
            if not self.robots.on_broker(live.stored.spec.robot, url):
                continue
            try:
                with self._locked(live.id, change=True, load=False, asked=False) as held:
                    if held is None or held.status is Status.ENDED:
                        continue
                    step = held.interaction.step_index
                    if not connected:
                        held.guard.say(
                            NoticeKind.ROBOT,
                            step,
                            f"The MQTT broker at {url} went away: the session paused, and no action "
                            "runs until it is back.",
                        )
                        self._pause_for_world(held)
                    elif held.status is Status.PAUSED and held.guard.said is not None:
                        held.guard.say(
                            NoticeKind.ROBOT,
                            step,
                            f"The MQTT broker at {url} is back: resume the session to go on.",
                        )
                        self._pause_for_world(held)  # paused: it stores and shows the new notice
            except Exception:
                log.exception("session %s: could not take in the broker's change", live.id)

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
        self.robots.follow(live.id, live.stored.spec.robot)
        # Not in the registry yet (it keeps this session's other callers waiting): no lock needed.
        out = live.performing
        if out is not None and not out.done and live.status is Status.RUNNING:
            # The server stopped while the action was out: nobody knows whether it ran. Say so.
            live.guard.say(
                NoticeKind.ROBOT,
                out.step,
                f"The server restarted while the robot had the action of step {out.step} "
                f"({out.action.label}). Check the robot; resuming sends the action again.",
            )
            self._change_status(live, Status.PAUSED)
        elif out is not None and live.status is Status.RUNNING:
            self._schedule_at(live.id, out.settle_by)
        if live.proposal is None:
            return live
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
        said = live.guard.said if status is Status.PAUSED else None
        live.info = self.store.set_status(live.id, status, pending=pending, notice=said)
        live.proposal = pending
        self._publish(live, "status", live.info)
        if status is Status.RUNNING and pending is not None:
            self._publish(live, "proposal", pending)
            self._schedule(live.id, pending)
        out = live.performing
        if status is Status.RUNNING and out is not None:  # the world's turn goes on where it stopped
            if not out.done:
                self._deliver(live)  # again: the robot performs a repeated step once
            else:
                live.performing = replace(out, settle_by=now + self._settle(live))
                self._publish(live, "performing", live.performing)
                self._schedule_at(live.id, live.performing.settle_by)
        if status is Status.ENDED:
            self.registry.evict(live)
            self.robots.unfollow(live.id, live.stored.spec.robot)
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
            spec = live.stored.spec
            expert = None if spec.observed else expert_action(record.state, spec)  # a real child has none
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
        if next_proposal is None:
            self._perform(live, record)  # the action goes out; the next proposal waits for the world
        else:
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
            if live is not None and live.world_due(self._now()):
                self._world_overdue(live)
                return 0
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
        self._schedule_at(session_id, proposal.deadline)

    def _schedule_at(self, session_id: str, at: datetime | None) -> None:
        if at is not None:
            self._timer.schedule(at.timestamp(), session_id)

    def _seen(self, session_id: str) -> None:
        for policy in self.policies:
            policy.seen(session_id)

    def _now(self) -> datetime:
        return datetime.fromtimestamp(self.clock.now(), UTC)
