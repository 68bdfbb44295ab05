"""One running session as a state machine: its pending proposal, its decisions, its history.

Plain Python with no threads, no clock and no storage: every transition is given the time and
returns what must be committed; the caller (:class:`~app.live.service.LiveService`) commits it,
then tells the session, then publishes. The rules, in one place:

- The session has at most one pending proposal, :class:`PendingProposal`, with an id
  (``"<session>:<step>"``), its window (the countdown policy's, :mod:`app.sessions.countdown`;
  none when it requires confirmation: low confidence, no countdown, or the attention guard asks
  for a choice), an absolute deadline ``proposed_at + window`` (none without a window or while
  paused) and its warnings (:mod:`app.sessions.warnings`). This object is the only copy in memory; the
  session row keeps its durable fields (id, step, times), written in the same transaction as the
  step before it.
- A decision names the proposal it answers. ``None`` or the proposed action accepts, another action
  overrides. The first decision wins. An identical repeat of the decision taken returns the same
  outcome; any other decision on a decided or timed-out proposal is a :class:`Conflict` that says,
  in words, what happened.
- At the deadline the proposal runs (``timed_out``, a passive acceptance), decided at the deadline,
  when the deadline timer gets to it. A decision that comes after the deadline is
  :class:`TooLate`, before the timer ran as after: the proposal is already the timer's.
- Pausing keeps the proposal without a deadline; resuming gives it a fresh one (and the attention
  guard counts time-outs again from none); ending drops it. A pause or an end that comes after the
  deadline but before the timer wins: the proposal has not run, and it does not.
- Excluding a decided step queues it to be forgotten before the next decision's learning
  (:meth:`~app.engine.Interaction.exclude`); the pending proposal stays as it was shown.
"""

from __future__ import annotations

import threading
from collections import OrderedDict, deque
from collections.abc import Iterable
from dataclasses import dataclass, replace
from datetime import datetime, timedelta

from app.domain import (
    Action,
    Condition,
    Decision,
    DecisionKind,
    ObservedBy,
    ProposalWarning,
    RobotStatus,
    Status,
    StepInput,
    WaitReason,
)
from app.engine import Interaction, State, StepRecord
from app.live.attention import AttentionGuard
from app.live.errors import Conflict, InvalidRequest, TooLate
from app.sessions.countdown import window_for
from app.sessions.warnings import WarningIndex
from app.store import Observation, SessionInfo

#: Decisions remembered per session for idempotent repeats (older ones are looked up in the log).
REMEMBERED_DECISIONS = 256


def proposal_id_for(session_id: str, step: int) -> str:
    """The id of a session's proposal for a step: stable across a restart (replay is deterministic)."""
    return f"{session_id}:{step}"


def step_of(session_id: str, proposal_id: str) -> int | None:
    """The step a canonical proposal id of this session names (``None`` for anything else)."""
    prefix = f"{session_id}:"
    digits = proposal_id[len(prefix) :] if proposal_id.startswith(prefix) else ""
    if not (digits.isascii() and digits.isdigit()) or digits != str(int(digits)):
        return None  # "<sid>:00", "<sid>:+0" or non-ASCII digits are not ids we hand out
    return int(digits)


@dataclass(frozen=True, slots=True)
class PendingProposal:
    """The proposal awaiting a decision, with its absolute deadline (``None``: wait for one)."""

    proposal_id: str
    step: int
    state: State
    action: Action | None
    """``None`` in a ``wizard`` session: nothing is proposed (the learner's guess is kept hidden)."""
    scores: tuple[float, ...]
    confidence: float
    proposed_at: datetime
    deadline: datetime | None
    window_s: float | None
    """The window the proposal was given; ``None``: it requires confirmation (no deadline)."""
    warnings: tuple[ProposalWarning, ...] = ()
    waits_because: WaitReason | None = None
    """Why it requires confirmation (``None`` when it has a window)."""
    shown_at: datetime | None = None
    """When a page first said it had drawn the proposal (the countdown restarted then); ``None``:
    no page has said so (the countdown runs from ``proposed_at``)."""

    @property
    def counting_from(self) -> datetime:
        """Where the countdown and the response time start: when it was shown, else proposed."""
        return self.shown_at or self.proposed_at

    @property
    def requires_confirmation(self) -> bool:
        """The proposal does not run by itself: it waits for an accept or an override."""
        return self.window_s is None

    @property
    def countdown_s(self) -> float | None:
        """The proposal's window (the name older clients read)."""
        return self.window_s


@dataclass(frozen=True, slots=True)
class Performing:
    """The last step's action, out in the world: the next proposal waits for it (``docs/robots.md``).

    A robot (or an operator) answers ``done`` or ``failed`` by ``answer_by``; with an observed child
    the step's state after is then the first observation that comes, or the latest at ``settle_by``.
    """

    step: int
    proposal_id: str
    action: Action
    sent_at: datetime
    """When the action was handed to the robot (or the operator), or, with no robot, decided."""
    delivered: bool
    """The robot has it (the broker acknowledged it; an operator's page shows it at once)."""
    answer_by: datetime | None = None
    """Without an answer by then the session pauses (``None``: no answer awaited, or paused)."""
    done_at: datetime | None = None
    """When the robot said it was done (with no robot: when the step was decided)."""
    robot_status: RobotStatus | None = None
    detail: str | None = None
    """What the robot said about a failure."""
    settle_by: datetime | None = None
    """Observed child, action done: with no fresh observation by then, the latest one is the state after."""

    @property
    def done(self) -> bool:
        """The action has been performed (or has no robot to wait for)."""
        return self.done_at is not None


@dataclass(frozen=True, slots=True)
class Outcome:
    """A decided (or timed-out) step and the proposal that follows it."""

    step: StepRecord
    next_proposal: PendingProposal | None


@dataclass(frozen=True, slots=True)
class Exclusion:
    """An excluded step as stored, and whether the learner forgets it (before its next decision)."""

    step: StepRecord
    learner_forgets: bool


class LiveSession:
    """One session in memory; ``lock`` is held by the caller around every call.

    ``setbacks`` are the ``(session id, step)`` its warnings draw on from the start (its own
    log's and its model's prior sessions', ``Store.setbacks``).
    """

    def __init__(
        self,
        info: SessionInfo,
        interaction: Interaction,
        history: Iterable[StepRecord],
        size: int,
        *,
        setbacks: Iterable[tuple[str, StepRecord]] = (),
    ):
        self.lock = threading.Lock()
        self.interaction = interaction
        self.proposal: PendingProposal | None = None
        self.history: deque[StepRecord] = deque(history, maxlen=size)
        self.decided: OrderedDict[str, Outcome] = OrderedDict()
        self.seq = 0
        """Events published so far (each event's ``seq``)."""
        spec = info.spec
        rule = None if spec.observed else spec.thresholds  # a real child's rule is not known
        self.guard = AttentionGuard.of(spec.guard, rule, self.history, info.status)
        if info.status is Status.PAUSED:
            self.guard.said = info.notice  # why it paused, as stored: a restart says it again
        self.warnings = WarningIndex()
        self.warnings.observe_all(setbacks)
        self._info = info
        self.performing: Performing | None = None
        """The last step's action while it is out in the world (a robot, an observed child)."""
        self.latest: Observation | None = None
        """The latest observation of an observed child (``None``: none yet, or simulated)."""
        self.shown_from: tuple[ObservedBy, str | None] = (ObservedBy.SIMULATED, None)
        """Who gave the state the interaction proposes on (and who coded it)."""

    @property
    def info(self) -> SessionInfo:
        """The session as last committed, with the attention guard's figures as of now."""
        return replace(self._info, attention=self.guard.figures())

    @info.setter
    def info(self, info: SessionInfo) -> None:
        self._info = info

    @property
    def stored(self) -> SessionInfo:
        """The session as last committed, without the guard's figures (no copy: the store's view)."""
        return self._info

    @property
    def id(self) -> str:
        return self._info.id

    @property
    def status(self) -> Status:
        return self._info.status

    @property
    def owner(self) -> str | None:
        """Who created the session (never changes; read without the lock)."""
        return self._info.owner

    # -- the world: observations and the robot ---------------------------------------------------

    @property
    def waits_for_world(self) -> bool:
        """Each step's action goes out and its outcome comes back before the next proposal."""
        spec = self._info.spec
        return spec.observed or spec.robot.answers

    @property
    def can_propose(self) -> bool:
        """Nothing is out in the world and, for an observed child, someone has coded them."""
        if self.performing is not None:
            return False
        return not self._info.spec.observed or self.latest is not None

    def observe_latest(self) -> None:
        """Show the interaction the latest observation: the next proposal is made on it."""
        if self.latest is not None:
            self.interaction.observe(self.latest.state)
            self.shown_from = (self.latest.source, self.latest.coder)

    def world_due(self, now: datetime) -> bool:
        """The robot's answer is overdue, or an observed child's settle time has passed."""
        p = self.performing
        if self.status is not Status.RUNNING or p is None:
            return False
        if not p.done:
            return p.answer_by is not None and p.answer_by <= now
        return p.settle_by is not None and p.settle_by <= now

    # -- proposals ---------------------------------------------------------------------------

    def make_proposal(self, now: datetime) -> PendingProposal:
        """The learner's proposal for the next step, its countdown starting ``now`` (not yet kept).

        Proposing is idempotent until the step is decided, so this is the pending proposal again
        when one is pending (with new times).
        """
        proposal = self.interaction.propose()
        step = self.interaction.step_index
        state: State = tuple(float(v) for v in self.interaction.observation)  # type: ignore[assignment]
        spec, confidence = self._info.spec, float(proposal.confidence)
        wizard, learner = spec.condition is Condition.WIZARD, self.interaction.learner
        window = None if self.guard.asking or wizard else window_for(spec, confidence)
        waits = WaitReason.WIZARD if wizard else None
        if window is None and not wizard:
            waits = WaitReason.NO_COUNTDOWN if spec.countdown_s is None else WaitReason.UNSURE
            waits = WaitReason.ASKING if self.guard.asking and waits is WaitReason.UNSURE else waits
        return PendingProposal(
            proposal_id=proposal_id_for(self.id, step),
            step=step,
            state=state,
            action=None if wizard else Action(int(proposal.action)),
            scores=tuple(float(s) for s in proposal.scores),
            confidence=float(proposal.confidence),
            proposed_at=now,
            deadline=None if window is None else now + timedelta(seconds=window),
            window_s=window,
            warnings=() if wizard else self.warnings.warnings(state, int(proposal.action), learner),
            waits_because=waits,
        )

    def restarted(self, now: datetime) -> PendingProposal | None:
        """The pending proposal with its countdown starting again ``now`` (resume: the supervisor is
        back, so the attention guard counts time-outs again from none); ``None`` while the world
        has the session's turn (an action out, an observed child not yet coded)."""
        self.guard.resumed()
        if self.proposal is None:
            if not self.can_propose:
                return None
            self.observe_latest()
            return self.make_proposal(now)
        window = self.proposal.window_s
        deadline = None if window is None else now + timedelta(seconds=window)
        return replace(self.proposal, proposed_at=now, deadline=deadline, shown_at=None)

    def due(self, now: datetime) -> bool:
        """True when the pending proposal's deadline has passed (it must run)."""
        p = self.proposal
        return (
            self.status is Status.RUNNING and p is not None and p.deadline is not None and p.deadline <= now
        )

    # -- decisions ---------------------------------------------------------------------------

    def repeat(self, proposal_id: str, requested: Action | None) -> Outcome | None:
        """The outcome an identical repeat gets; ``None`` if the proposal was not decided here."""
        previous = self.decided.get(proposal_id)
        return None if previous is None else judge_repeat(previous, requested)

    def check_answer(self, requested: Action | None) -> None:
        """:class:`InvalidRequest` for an accept in a ``wizard`` session (nothing was proposed)."""
        if requested is None and self._info.spec.condition is Condition.WIZARD:
            raise InvalidRequest("nothing is proposed in a wizard session: the decision must name an action")

    def check_pending(self, proposal_id: str, now: datetime) -> PendingProposal:
        """The pending proposal a decision at ``now`` may answer; :class:`Conflict` otherwise
        (:class:`TooLate` once its deadline has passed)."""
        if self.status is not Status.RUNNING:
            raise Conflict(f"the session is {self.status}: it takes no decisions")
        pending = self.proposal
        if pending is None or proposal_id != pending.proposal_id:
            current = f"the one for step {pending.step}" if pending else "none"
            raise Conflict(f"that proposal is not pending (the pending proposal is {current})")
        if self.due(now):
            assert pending.deadline is not None and pending.action is not None  # a wizard's has no deadline
            raise TooLate(
                f"too late: this step timed out at {pending.deadline:%H:%M:%S} and the proposed "
                f"{pending.action.label} runs (a passive acceptance)"
            )
        return pending

    def shown(self, proposal_id: str, now: datetime) -> PendingProposal | None:
        """The pending proposal with its countdown restarted ``now``, the first time a page says it
        drew it; ``None`` when nothing changes (another proposal, shown already, no countdown,
        paused, or its deadline passed: the deadline rules, the report came too late)."""
        p = self.proposal
        if p is None or p.proposal_id != proposal_id or p.shown_at is not None or self.due(now):
            return None
        if self.status is not Status.RUNNING or p.deadline is None or p.window_s is None:
            return None
        return replace(p, shown_at=now, deadline=now + timedelta(seconds=p.window_s))

    def execute(
        self,
        answer: Decision,
        decided_at: datetime,
        decided_by: str | None = None,
        *,
        input: StepInput | None = None,
        watched: bool | None = None,
    ) -> tuple[StepRecord, PendingProposal | None]:
        """Run the pending proposal's step with ``answer``; the record and the next proposal
        (``None`` when the action must go out into the world first: :attr:`waits_for_world`).

        The interaction moves on (the learner has learnt): if committing what this returns fails,
        the session must be dropped and rebuilt from its log.
        """
        pending = self.proposal
        assert pending is not None, "execute() needs a pending proposal"
        record = replace(
            self.interaction.decide(answer),
            proposal_id=pending.proposal_id,
            proposed_at=pending.proposed_at,
            deadline=pending.deadline,
            decided_at=decided_at,
            window_s=pending.window_s,
            requires_confirmation=pending.requires_confirmation,
            decided_by=decided_by,
            input=input,
            watched=watched,
            state_source=self.shown_from[0],
            state_coder=self.shown_from[1],
        )
        # The next proposal's window and warnings already know this step.
        self.guard.observe(record)
        self.warnings.observe(self.id, record)
        return record, None if self.waits_for_world else self.make_proposal(decided_at)

    def excluded(self, record: StepRecord, changed: bool) -> Exclusion:
        """Take in a step whose exclusion is now durable: forget it, keep the stored record."""
        if changed:
            self.interaction.exclude(record)
            self.warnings.forget_override(self.id, record.step)
            for i, kept in enumerate(self.history):
                if kept.step == record.step:
                    self.history[i] = record
            outcome = self.decided.get(record.proposal_id or "")
            if outcome is not None:
                self.decided[record.proposal_id or ""] = Outcome(record, outcome.next_proposal)
        return Exclusion(record, self.interaction.forgets)

    def finished(self, record: StepRecord, next_proposal: PendingProposal | None, info: SessionInfo) -> None:
        """Take in the last step completed by the world (now durable) and the proposal after it."""
        self.info = info
        self.performing = None
        self.proposal = next_proposal
        if self.history and self.history[-1].step == record.step:
            self.history[-1] = record
        if record.proposal_id is not None and record.proposal_id in self.decided:
            self.decided[record.proposal_id] = Outcome(record, next_proposal)

    def committed(
        self, record: StepRecord, next_proposal: PendingProposal | None, info: SessionInfo
    ) -> Outcome:
        """Take in a step that is now durable, with the session as its transaction left it."""
        self.info = info
        self.history.append(record)
        self.proposal = next_proposal
        outcome = Outcome(record, next_proposal)
        assert record.proposal_id is not None
        self.decided[record.proposal_id] = outcome
        while len(self.decided) > REMEMBERED_DECISIONS:
            self.decided.popitem(last=False)
        return outcome

    def next_seq(self) -> int:
        """The ``seq`` of the next event (called once per event, after its commit)."""
        self.seq += 1
        return self.seq


def judge_repeat(previous: Outcome, requested: Action | None) -> Outcome:
    """An identical repeat gets the same outcome; anything else is a :class:`Conflict` in words."""
    step = previous.step
    when = f" at {step.decided_at:%H:%M:%S}" if step.decided_at else ""
    if step.decision is DecisionKind.TIMED_OUT:
        raise Conflict(
            f"too late: this step timed out{when} and the proposed {step.proposed_action.label} ran "
            "(a passive acceptance)"
        )
    wanted = step.proposed_action if requested is None else requested
    if wanted == step.executed_action:
        return previous
    words = {DecisionKind.ACCEPTED: "accepted", DecisionKind.CHOSEN: "chosen:"}
    how = words.get(step.decision, "overridden with")
    raise Conflict(f"this step was already decided{when}: {how} {step.executed_action.label}")
