"""The live page's fragments: each part of the page a typed view with its template and SSE event.

The live page (``templates/live.html``) is made of parts the server renders: the session bar
(:class:`SessionBar`, event ``header``), the proposal card (:class:`ProposalCard`, ``proposal``),
the child's gauges (:class:`Gauges`, ``child``), the last step (:class:`LastStep`, ``outcome``)
and the recent steps (:class:`RecentSteps`, ``recent``; one new step :class:`RecentStep`,
``recent-item``, or one redrawn in place, ``patch``). The page also receives what its screen
reader says (:class:`Said`, ``say-proposal`` and ``say-outcome``), the charts' data
(:class:`ChartHistory`, ``history``, and :class:`ChartPoint`, ``point``: JSON) and the end
(:class:`Ended`, ``ended``).

A real session's world (``docs/robots.md``) has two more parts, on the live page and on the
observer page: the child as last observed (:class:`WorldChild`, ``world-child``) and what the
robot is doing now (:class:`WorldAction`, ``world-action``). The observer page's bar is
:class:`ObserverBar` (``observer-bar``); its stream's events are :func:`observer_changes`.

Each part is built here once: from a snapshot (:meth:`LivePage.of`: the first paint and a stream's
first events) and from each live event (:func:`changes`), with the same constructors; the words
they hold come from :mod:`app.web.present`. :mod:`app.web.events` sends them, :mod:`app.web.pages`
prints the whole page.
"""

from __future__ import annotations

import json
import secrets
from dataclasses import dataclass, field
from typing import ClassVar, Literal

from jinja2 import Environment
from markupsafe import escape

from app.domain import ACTION_NAMES, STATE_NAMES, RobotKind, Status
from app.engine import StepRecord
from app.live.broker import Event
from app.live.session import PendingProposal, Performing
from app.live.snapshot import Snapshot
from app.store import Observation, SessionInfo
from app.web.coaching_views import CoachLine, coach_line
from app.web.present import (
    ACTION_WORDS,
    Header,
    Outcome,
    Proposal,
    Reading,
    Recent,
    chart_point,
    header,
    outcome,
    proposal,
    world_wait,
)
from app.web.present import readings as readings_of
from app.web.present import recent as recent_of
from app.web.views import Fragment, View

RECENT_STEPS = 30
"""Lines in the recent-steps list."""


@dataclass(frozen=True, slots=True)
class SessionBar(View):
    """The session's status, counters and the controls that fit it (Pause or Resume, End)."""

    event: ClassVar[str] = "header"
    template: ClassVar[str] = "_header.html"
    session: Header
    stop: bool = False
    """The emergency stop's button: a real session's (an observed child, a robot that answers)."""

    @classmethod
    def of(cls, info: SessionInfo) -> SessionBar:
        return cls(header(info), world_of(info))


@dataclass(frozen=True, slots=True)
class ProposalCard(View):
    """The pending proposal and the buttons that decide it, or why there is none (paused, ended)."""

    event: ClassVar[str] = "proposal"
    template: ClassVar[str] = "_proposal.html"
    session_id: str
    status: Status
    proposal: Proposal | None
    """``None`` while paused or ended (and before the first proposal)."""
    actions: tuple[str, ...] = ACTION_NAMES
    """One override button each."""
    waiting: str | None = None
    """Running with no proposal because the world has the turn: why (``None``: no such reason)."""

    @classmethod
    def of(
        cls, session_id: str, status: Status, pending: PendingProposal | None, waiting: str | None = None
    ) -> ProposalCard:
        shown = None if pending is None else proposal(pending, session_id)
        return cls(session_id, status, shown, waiting=waiting if shown is None else None)


@dataclass(frozen=True, slots=True)
class Gauges(View):
    """The child's state, a gauge per part, read against the child's thresholds."""

    event: ClassVar[str] = "child"
    template: ClassVar[str] = "_gauges.html"
    readings: tuple[Reading, ...]
    """Empty before the first proposal."""

    @classmethod
    def of(cls, state: tuple[float, ...] | None, info: SessionInfo) -> Gauges:
        return cls(() if state is None else tuple(readings_of(state, info)))


@dataclass(frozen=True, slots=True)
class LastStep(View):
    """What the last step did, why it went badly if it did, and (coach mode) the expert's line."""

    event: ClassVar[str] = "outcome"
    template: ClassVar[str] = "_outcome.html"
    outcome: Outcome | None
    """``None`` before the first step."""
    coach: CoachLine | None
    """``None`` with coach mode off."""

    @classmethod
    def of(cls, record: StepRecord | None, info: SessionInfo) -> LastStep:
        if record is None:
            return cls(None, None)
        return cls(outcome(record, info), coach_line(record, info))

    @property
    def announcement(self) -> str:
        """What a screen reader says of the step, once."""
        said = "" if self.outcome is None else self.outcome.announcement
        return f"{said} {self.coach.announcement}" if self.coach else said


@dataclass(frozen=True, slots=True)
class RecentStep(View):
    """One line of the recent steps: new (added on top), or redrawn in place (its learning undone)."""

    template: ClassVar[str] = "_recent_item.html"
    session_id: str
    line: Recent
    in_place: bool = False
    """Replace the line already on the page (by its id) instead of adding one."""

    @property
    def event(self) -> str:
        return "patch" if self.in_place else "recent-item"

    @classmethod
    def of(cls, record: StepRecord, info: SessionInfo, in_place: bool = False) -> RecentStep:
        return cls(info.id, recent_of(record, info), in_place)


@dataclass(frozen=True, slots=True)
class RecentSteps(View):
    """The newest steps, newest first."""

    event: ClassVar[str] = "recent"
    template: ClassVar[str] = "_recent.html"
    steps: tuple[RecentStep, ...]


@dataclass(frozen=True, slots=True)
class Said:
    """A sentence for the screen reader (its live region), sent as escaped text."""

    event: Literal["say-proposal", "say-outcome"]
    text: str

    def render(self, env: Environment) -> str:
        return str(escape(self.text))


@dataclass(frozen=True, slots=True)
class ChartHistory:
    """The charts' steps from scratch (JSON; the page's script draws them)."""

    event: ClassVar[str] = "history"
    server_time: str
    """ISO time of the server's clock (the page's countdown corrects its own clock by it)."""
    steps: tuple[dict[str, object], ...]

    def render(self, env: Environment) -> str:
        body = {"server_time": self.server_time, "steps": list(self.steps)}
        return json.dumps(body, separators=(",", ":"))


@dataclass(frozen=True, slots=True)
class ChartPoint:
    """One more step for the charts (JSON)."""

    event: ClassVar[str] = "point"
    point: dict[str, object]

    def render(self, env: Environment) -> str:
        return json.dumps(self.point, separators=(",", ":"))


@dataclass(frozen=True, slots=True)
class Ended:
    """The session has ended: the page closes its stream (``sse-close="ended"``)."""

    event: ClassVar[str] = "ended"

    def render(self, env: Environment) -> str:
        return "ended"


# == the world: the observed child, the robot's action, the observer page's bar ====================


@dataclass(frozen=True, slots=True)
class ChildValue:
    """One of an observation's three values, as a page prints it."""

    name: str
    text: str
    percent: int


@dataclass(frozen=True, slots=True)
class WorldChild(View):
    """An observed child as last coded: three values, who coded them and when."""

    event: ClassVar[str] = "world-child"
    template: ClassVar[str] = "_world_child.html"
    observed: bool
    """The session's child is observed (else: the simulated child, nothing to code)."""
    values: tuple[ChildValue, ...] = ()
    """Empty before the first observation."""
    coder: str | None = None
    source: str | None = None
    at: str | None = None
    """ISO time of the observation (the page's script says how long ago)."""
    clock: str | None = None
    """The same as HH:MM:SS UTC (what the page says without its script)."""

    @classmethod
    def of(cls, observed: bool, latest: Observation | None) -> WorldChild:
        if latest is None:
            return cls(observed)
        values = tuple(
            ChildValue(name, f"{v:.2f}", round(100 * v))
            for name, v in zip(STATE_NAMES, latest.state, strict=True)
        )
        at = latest.at
        return cls(True, values, latest.coder, str(latest.source), at.isoformat(), f"{at:%H:%M:%S}")


WorldState = Literal["idle", "proposed", "unsent", "out", "settling", "done"]


@dataclass(frozen=True, slots=True)
class WorldAction(View):
    """What the robot is doing now: nothing, a proposal the supervisor decides, or an action out in
    the world (could not be sent, sent and awaited, done and waiting for the child to be seen)."""

    event: ClassVar[str] = "world-action"
    template: ClassVar[str] = "_world_action.html"
    session_id: str
    state: WorldState
    step: int | None = None
    action: str | None = None
    until: str | None = None
    """ISO time: by when the robot must answer (``out``), or the child be seen (``settling``)."""
    settle_s: int | None = None
    """``settling``: how many seconds the session waits for the child to be observed."""

    @classmethod
    def of(
        cls, session_id: str, performing: Performing | None, pending: PendingProposal | None = None
    ) -> WorldAction:
        if performing is None:
            if pending is not None and pending.action is not None:
                return cls(session_id, "proposed", pending.step, pending.action.label)
            return cls(session_id, "idle")
        p = performing
        action = p.action.label
        if not p.delivered:
            return cls(session_id, "unsent", p.step, action)
        if not p.done:
            until = None if p.answer_by is None else p.answer_by.isoformat()
            return cls(session_id, "out", p.step, action, until)
        if p.settle_by is not None and p.done_at is not None:
            wait = max(0, round((p.settle_by - p.done_at).total_seconds()))
            return cls(session_id, "settling", p.step, action, p.settle_by.isoformat(), wait)
        return cls(session_id, "done", p.step, action)


@dataclass(frozen=True, slots=True)
class ObserverBar(View):
    """The observer page's bar: the session's status and step, its notice, the emergency stop."""

    event: ClassVar[str] = "observer-bar"
    template: ClassVar[str] = "_observer_bar.html"
    session: Header

    @classmethod
    def of(cls, info: SessionInfo) -> ObserverBar:
        return cls(header(info))


def world_of(info: SessionInfo) -> bool:
    """The session has a world to draw: an observed child, or a robot that answers."""
    return info.spec.observed or info.spec.robot.answers


def waiting_card(
    info: SessionInfo, performing: Performing | None, latest: Observation | None
) -> ProposalCard:
    """The proposal card of a running session with no proposal: why the world has the turn."""
    first = info.spec.observed and latest is None and performing is None
    said = world_wait(
        performing.step if performing else None, performing.action.label if performing else None, first
    )
    return ProposalCard(info.id, info.status, None, waiting=said if world_of(info) else None)


@dataclass(frozen=True, slots=True)
class LivePage(View):
    """Every part of the live page, from a snapshot: the first paint and a stream's first events."""

    template: ClassVar[str] = "live.html"
    header: SessionBar
    proposal: ProposalCard
    child: Gauges
    outcome: LastStep
    recent: RecentSteps
    history: ChartHistory
    blind: bool = False
    """The supervisor is a study's participant: the page names no learner (the blind)."""
    view: str = field(default_factory=lambda: secrets.token_hex(8))
    """This page load's name: its stream and its "hidden" / "visible" reports carry it
    (:mod:`app.live.presence`)."""
    action_words: dict[str, str] = field(default_factory=lambda: dict(ACTION_WORDS))
    """What each action does to the child (said under the buttons)."""
    world_child: WorldChild | None = None
    """The observed child and the robot's action (``None``: a simulated child, a simulated robot)."""
    world_action: WorldAction | None = None
    robot: str = RobotKind.SIMULATED.value
    """Where the action goes: ``operator`` shows the Done and Could not buttons."""
    owner: bool = False
    """The person looking owns the session: the observers form is theirs."""
    observers: tuple[str, ...] = ()

    @classmethod
    def of(cls, snap: Snapshot, *, blind: bool = False, viewer: str | None = None) -> LivePage:
        info = snap.session
        last = snap.history[-1] if snap.history else None
        state = snap.proposal.state if snap.proposal else (last.state_after if last else None)
        card = ProposalCard.of(info.id, info.status, snap.proposal)
        if snap.proposal is None and info.status is Status.RUNNING:
            card = waiting_card(info, snap.performing, snap.latest)
        world = world_of(info)
        return cls(
            SessionBar.of(info),
            card,
            Gauges.of(state, info),
            LastStep.of(last, info),
            RecentSteps(tuple(RecentStep.of(s, info) for s in reversed(snap.history[-RECENT_STEPS:]))),
            ChartHistory(snap.server_time.isoformat(), tuple(chart_point(s) for s in snap.history)),
            blind,
            world_child=WorldChild.of(info.spec.observed, snap.latest) if world else None,
            world_action=WorldAction.of(info.id, snap.performing, snap.proposal) if world else None,
            robot=info.spec.robot.kind.value,
            owner=viewer is not None and viewer == info.owner,
            observers=tuple(info.observers),
        )

    def fragments(self) -> list[Fragment]:
        """The stream's first events, in order: every part, what to say, the charts, the end."""
        parts: list[Fragment] = [self.header, self.proposal, self.child, self.outcome, self.recent]
        if self.world_child is not None and self.world_action is not None:
            parts += [self.world_child, self.world_action]
        if self.proposal.proposal is not None:
            parts.append(Said("say-proposal", self.proposal.proposal.announcement))
        parts.append(self.history)
        if self.header.session.ended:
            parts.append(Ended())
        return parts


def changes(event: Event) -> list[Fragment]:
    """The parts of the page a live event changes, in the order the page receives them."""
    if event.kind == "step":
        record, info = event.data
        last = LastStep.of(record, info)
        return [
            SessionBar.of(info),
            Gauges.of(record.state_after, info),
            last,
            RecentStep.of(record, info),
            Said("say-outcome", last.announcement),
            ChartPoint(chart_point(record)),
        ]
    if event.kind == "performed":  # the world answered the last step: its state after, its robot
        record, info = event.data
        after: list[Fragment] = [
            SessionBar.of(info),
            Gauges.of(record.state_after, info),
            RecentStep.of(record, info, in_place=True),
            WorldAction.of(info.id, None),
        ]
        if info.status is Status.RUNNING and info.pending_proposal_id is None:
            after.append(waiting_card(info, None, None))
        return after
    if event.kind == "performing":  # the action is out: the world has the turn, no proposal
        out: Performing = event.data
        words = world_wait(out.step, out.action.label, False)
        card = ProposalCard(event.session_id, Status.RUNNING, None, waiting=words)
        return [WorldAction.of(event.session_id, out), card, Said("say-proposal", words)]
    if event.kind == "observation":
        return [WorldChild.of(True, event.data)]
    if event.kind == "exclusion":
        record, info = event.data
        said = f"Step {record.step} is marked as a mistake: its learning is taken back."
        return [SessionBar.of(info), RecentStep.of(record, info, in_place=True), Said("say-outcome", said)]
    if event.kind == "proposal":
        card = ProposalCard.of(event.session_id, Status.RUNNING, event.data)
        assert card.proposal is not None
        if event.data.shown_at is not None:  # its countdown restarted as a page drew it: said already
            return [card]
        return [card, Said("say-proposal", card.proposal.announcement)]
    info = event.data  # a status: paused, running, ended
    bar = SessionBar.of(info)
    parts: list[Fragment] = [bar]
    if info.status is not Status.RUNNING:  # running again: the proposal event that follows redraws the card
        ended = info.status is Status.ENDED
        said = "The session has ended." if ended else "Paused: the countdown is stopped."
        parts += [ProposalCard(info.id, info.status, None), Said("say-proposal", said)]
    elif info.pending_proposal_id is None and world_of(info):  # running, the world's turn (or no child yet)
        parts.append(waiting_card(info, None, None))
    if info.status is Status.ENDED:
        parts.append(Ended())
    return parts


def observer_changes(event: Event) -> list[Fragment]:
    """The parts of the observer page a live event changes: its bar, the child, the robot's action."""
    if event.kind in ("step", "performed", "exclusion"):
        _record, info = event.data
        parts: list[Fragment] = [ObserverBar.of(info)]
        if event.kind == "performed":
            parts.append(WorldAction.of(info.id, None))
        return parts
    if event.kind == "performing":
        return [WorldAction.of(event.session_id, event.data)]
    if event.kind == "observation":
        return [WorldChild.of(True, event.data)]
    if event.kind == "proposal":
        return [WorldAction.of(event.session_id, None, event.data)]
    info = event.data
    parts = [ObserverBar.of(info)]
    return [*parts, Ended()] if info.status is Status.ENDED else parts
