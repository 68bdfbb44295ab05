"""Server-sent events: a snapshot first on every connection, then the session's events.

Two streams follow a session, both fed by the broker:

- ``/api/sessions/{id}/events`` for scripts: JSON, one SSE event per live event (``docs/api.md``).
- ``/sessions/{id}/stream`` for the live page: HTML fragments, each SSE event named after the
  part of the page it replaces (``header``, ``proposal``, ``child``, ``outcome``, ``recent``,
  ``recent-item``, ``say-proposal``, ``say-outcome``, and ``patch``, whose content replaces
  elements by their id), which htmx's SSE extension swaps in by
  that name; plus the two the page's own script reads, ``history`` and ``point`` (JSON for the
  charts), and ``ended`` (the page closes its stream) and ``stopping`` (the server is going).

The snapshot makes a reload or a dropped connection harmless: it carries the pending proposal with
its absolute deadline, the state and the recent history, and the events that follow are only
those committed after it (each event has a per-session ``seq``; older ones are skipped). Each
live event is serialised once, however many streams follow its session.
"""

from __future__ import annotations

import secrets
from collections.abc import AsyncIterator, Callable, Iterable
from dataclasses import dataclass
from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.sse import EventSourceResponse, ServerSentEvent
from jinja2 import Environment
from pydantic import BaseModel

from app.domain import Permission
from app.live.broker import CLOSED, Event, Subscription
from app.live.service import LiveService
from app.live.snapshot import Snapshot
from app.store import SessionInfo
from app.web.auth import UserDep, allow, api_user, page_user
from app.web.blind import BlindDep
from app.web.deps import BrokerDep, LiveDep, TemplatesDep
from app.web.fragments import LivePage, changes
from app.web.schemas import (
    ProposalEventOut,
    ProposalOut,
    SessionOut,
    SnapshotOut,
    StatusEventOut,
    StepEventOut,
    StepOut,
)
from app.web.views import Fragment
from app.web.world_schemas import ObservationEventOut, ObservationOut, PerformingEventOut, PerformingOut

#: How long a browser waits before it reconnects (ms).
RETRY_MS = 1000
#: What a page's view id may be (the live page makes one per load: ``LivePage.view``).
VIEW_PATTERN = r"^[A-Za-z0-9_-]{1,64}$"

router = APIRouter(tags=["events"], dependencies=[Depends(api_user), allow(Permission.SUPERVISE)])
#: The live page's stream: signed in through the page (a redirect to /login, not a 401).
page_router = APIRouter(
    include_in_schema=False, dependencies=[Depends(page_user), allow(Permission.SUPERVISE)]
)


async def existing_session(session_id: str, live: LiveDep) -> SessionInfo:
    """The session, or 404 before the stream starts."""
    return await run_in_threadpool(live.get, session_id)


async def subscription(
    session_id: str,
    _session: Annotated[SessionInfo, Depends(existing_session)],
    user: UserDep,
    broker: BrokerDep,
) -> AsyncIterator[Subscription]:
    """The stream's subscription, counted as the person's: refused with 429 before the stream
    starts when they (or the session) have as many as the server allows; closed when it ends."""
    sub = broker.subscribe(session_id, owner=user.user.username)
    try:
        yield sub
    finally:
        sub.close()


def end_streams(app: object) -> None:
    """End every open stream now, saying so to the pages (the server calls it as shutdown starts).

    Streams never end by themselves: without this, shutdown waits for them until its timeout and
    then cancels them mid-response.
    """
    state = getattr(app, "state", None)  # the FastAPI app (what uvicorn was given)
    if state is None:
        return
    state.streams_ending = True
    services = getattr(state, "services", None)
    if services is not None:
        services.broker.close()


# == JSON, for scripts =============================================================================


def encode(event: Event, blind: bool = False) -> ServerSentEvent:
    """One live event as SSE (JSON data, the kind as the event name, ``seq`` as the id); ``blind``:
    as a study's participant reads it (``app/web/blind.py``).

    Serialised once per event and view, however many streams follow the session (pydantic's
    ``model_dump_json``, not FastAPI's generic encoder, which costs ten times more on the loop).
    """
    key = "sse-blind" if blind else "sse"
    cached = event.encoded.get(key)
    if cached is not None:
        return cached
    body: BaseModel
    if event.kind in ("step", "exclusion", "performed"):
        record, info = event.data
        step, session = StepOut.model_validate(record), SessionOut.model_validate(info)
        if blind:
            step, session = step.blinded(), session.blinded()
        body = StepEventOut(seq=event.seq, step=step, session=session)
    elif event.kind == "proposal":
        proposal = ProposalOut.model_validate(event.data)
        body = ProposalEventOut(seq=event.seq, proposal=proposal.blinded() if blind else proposal)
    elif event.kind == "performing":
        body = PerformingEventOut(seq=event.seq, performing=PerformingOut.model_validate(event.data))
    elif event.kind == "observation":
        body = ObservationEventOut(seq=event.seq, observation=ObservationOut.model_validate(event.data))
    else:
        session = SessionOut.model_validate(event.data)
        body = StatusEventOut(seq=event.seq, session=session.blinded() if blind else session)
    sse = ServerSentEvent(event=event.kind, raw_data=body.model_dump_json(), id=str(event.seq))
    event.encoded[key] = sse
    return sse


def json_snapshot(snap: Snapshot, _env: Environment | None = None) -> list[ServerSentEvent]:
    """The first event of a script's stream."""
    body = SnapshotOut.model_validate(snap).model_dump_json()
    return [ServerSentEvent(event="snapshot", raw_data=body, id=str(snap.seq), retry=RETRY_MS)]


def json_events(event: Event, _env: Environment | None = None) -> list[ServerSentEvent]:
    """A live event for a script's stream."""
    return [encode(event)]


def blind_snapshot(snap: Snapshot, _env: Environment | None = None) -> list[ServerSentEvent]:
    """The first event of a study participant's stream, under the blind."""
    body = SnapshotOut.model_validate(snap).blinded().model_dump_json()
    return [ServerSentEvent(event="snapshot", raw_data=body, id=str(snap.seq), retry=RETRY_MS)]


def blind_events(event: Event, _env: Environment | None = None) -> list[ServerSentEvent]:
    """A live event for a study participant's stream, under the blind."""
    return [encode(event, blind=True)]


# == HTML fragments, for the live page =============================================================


#: The last event of a page's stream when the server stops (the page says so and reconnects).
STOPPING = ServerSentEvent(event="stopping", raw_data="stopping")


def as_events(parts: Iterable[Fragment], env: Environment | None, seq: int) -> list[ServerSentEvent]:
    """Fragments as SSE events: each named after its place on the page, ``seq`` as the id."""
    assert env is not None, "the page's fragments need the templates"
    return [ServerSentEvent(event=p.event, raw_data=p.render(env).strip(), id=str(seq)) for p in parts]


@dataclass(frozen=True, slots=True)
class FragmentStream:
    """A page's stream of HTML fragments: the page's parts from scratch first (``whole``), then the
    parts each live event changes (``changed``), rendered once per event for every page of the
    kind that follows it (kept in the event under ``key``)."""

    whole: Callable[[Snapshot], Iterable[Fragment]]
    changed: Callable[[Event], Iterable[Fragment]]
    key: str

    def snapshot(self, snap: Snapshot, env: Environment | None) -> list[ServerSentEvent]:
        """The first events of the stream: every part of the page."""
        events = as_events(self.whole(snap), env, snap.seq)
        events[0].retry = RETRY_MS
        return events

    def events(self, event: Event, env: Environment | None) -> list[ServerSentEvent]:
        """A live event as the fragments it changes, rendered once for every such page."""
        cached = event.encoded.get(self.key)
        if cached is None:
            cached = event.encoded[self.key] = as_events(self.changed(event), env, event.seq)
        return list(cached)

    def follow(
        self, request: Request, live: LiveService, sub: Subscription, session_id: str, env: Environment
    ) -> AsyncIterator[ServerSentEvent]:
        """The stream itself (:func:`stream`): it says ``stopping`` last when the server goes."""
        state = request.app.state

        def goodbye() -> list[ServerSentEvent]:
            return [STOPPING] if getattr(state, "streams_ending", False) else []

        return stream(live, sub, session_id, first=self.snapshot, each=self.events, last=goodbye, env=env)


#: The live page's stream (its parts: :class:`~app.web.fragments.LivePage`).
LIVE_PAGE = FragmentStream(whole=lambda snap: LivePage.of(snap).fragments(), changed=changes, key="page")
page_snapshot = LIVE_PAGE.snapshot
page_events = LIVE_PAGE.events


# == the streams ===================================================================================


async def stream(
    live: LiveService,
    sub: Subscription,
    session_id: str,
    *,
    first: Callable[[Snapshot, Environment | None], list[ServerSentEvent]] = json_snapshot,
    each: Callable[[Event, Environment | None], list[ServerSentEvent]] = json_events,
    last: Callable[[], list[ServerSentEvent]] = list,
    env: Environment | None = None,
) -> AsyncIterator[ServerSentEvent]:
    """Snapshot, then every later event, until the client goes or the server stops (then ``last``).

    ``sub`` is taken before the snapshot (:func:`subscription`), so that nothing falls in between."""
    try:
        snap = await run_in_threadpool(live.snapshot, session_id)
        for sse in await run_in_threadpool(first, snap, env):
            yield sse
        while True:
            event = await sub.get()
            if event is CLOSED:
                for sse in last():
                    yield sse
                return
            if event.seq <= snap.seq:
                continue
            for sse in each(event, env):
                yield sse
    finally:
        sub.close()


@router.get(
    "/api/sessions/{session_id}/events",
    response_class=EventSourceResponse,
    responses={401: {"description": "not signed in"}, 404: {"description": "no such session"}},
)
async def follow_events(
    session_id: str,
    sub: Annotated[Subscription, Depends(subscription)],
    live: LiveDep,
    blind: BlindDep,
) -> AsyncIterator[ServerSentEvent]:
    """``text/event-stream``: ``snapshot`` first, then ``step``, ``proposal`` and ``status``
    (a study's participant reads them under the blind: ``docs/studies.md``).

    While it is open, a client is there for the session: its countdowns run (``docs/supervision.md``)."""
    first, each = (blind_snapshot, blind_events) if blind else (json_snapshot, json_events)
    live.presence.follower_opened(session_id)
    try:
        async for event in stream(live, sub, session_id, first=first, each=each):
            yield event
    finally:
        live.presence.follower_closed(session_id)


@page_router.get("/sessions/{session_id}/stream", response_class=EventSourceResponse)
async def page_stream(
    request: Request,
    session_id: str,
    sub: Annotated[Subscription, Depends(subscription)],
    live: LiveDep,
    templates: TemplatesDep,
    view: Annotated[str, Query(max_length=64, pattern=VIEW_PATTERN)] = "",
) -> AsyncIterator[ServerSentEvent]:
    """The live page's stream: HTML fragments named after the parts of the page they replace.

    ``view`` names the page (one per page load, :class:`~app.web.fragments.LivePage`): while the
    stream is open the page is open, and it says when it is hidden (``docs/supervision.md``)."""
    view = view or secrets.token_hex(8)  # a stream that did not name its page is a page of its own
    live.presence.page_opened(session_id, view)
    try:
        async for event in LIVE_PAGE.follow(request, live, sub, session_id, templates.env):
            yield event
    finally:
        live.presence.page_closed(session_id, view)
