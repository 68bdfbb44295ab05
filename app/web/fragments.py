"""The live page's fragments: each part of the page a typed view with its template and SSE event.

The live page (``templates/live.html``) is made of parts the server renders: the session bar
(:class:`SessionBar`, event ``header``), the proposal card (:class:`ProposalCard`, ``proposal``),
the child's gauges (:class:`Gauges`, ``child``), the last step (:class:`LastStep`, ``outcome``)
and the recent steps (:class:`RecentSteps`, ``recent``; one new step :class:`RecentStep`,
``recent-item``, or one redrawn in place, ``patch``). The page also receives what its screen
reader says (:class:`Said`, ``say-proposal`` and ``say-outcome``), the charts' data
(:class:`ChartHistory`, ``history``, and :class:`ChartPoint`, ``point``: JSON) and the end
(:class:`Ended`, ``ended``).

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

from app.domain import ACTION_NAMES, Status
from app.engine import StepRecord
from app.live.broker import Event
from app.live.session import PendingProposal
from app.live.snapshot import Snapshot
from app.store import SessionInfo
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

    @classmethod
    def of(cls, info: SessionInfo) -> SessionBar:
        return cls(header(info))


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

    @classmethod
    def of(cls, session_id: str, status: Status, pending: PendingProposal | None) -> ProposalCard:
        return cls(session_id, status, None if pending is None else proposal(pending, session_id))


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

    @classmethod
    def of(cls, snap: Snapshot, *, blind: bool = False) -> LivePage:
        info = snap.session
        last = snap.history[-1] if snap.history else None
        state = snap.proposal.state if snap.proposal else (last.state_after if last else None)
        return cls(
            SessionBar.of(info),
            ProposalCard.of(info.id, info.status, snap.proposal),
            Gauges.of(state, info),
            LastStep.of(last, info),
            RecentSteps(tuple(RecentStep.of(s, info) for s in reversed(snap.history[-RECENT_STEPS:]))),
            ChartHistory(snap.server_time.isoformat(), tuple(chart_point(s) for s in snap.history)),
            blind,
        )

    def fragments(self) -> list[Fragment]:
        """The stream's first events, in order: every part, what to say, the charts, the end."""
        parts: list[Fragment] = [self.header, self.proposal, self.child, self.outcome, self.recent]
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
        return [
            SessionBar.of(info),
            Gauges.of(record.state_after, info),
            RecentStep.of(record, info, in_place=True),
        ]
    if event.kind in ("performing", "observation"):
        return []  # the page's world panel is not drawn from these yet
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
    if info.status is Status.ENDED:
        parts.append(Ended())
    return parts
