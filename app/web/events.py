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

import json
from collections.abc import AsyncIterator, Callable, Iterable
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.sse import EventSourceResponse, ServerSentEvent
from jinja2 import Environment
from markupsafe import escape
from pydantic import BaseModel

from app.domain import ACTION_NAMES, Permission
from app.live.broker import CLOSED, Broker, Event
from app.live.service import LiveService
from app.live.snapshot import Snapshot
from app.store import SessionInfo
from app.web.auth import allow, api_user, page_user
from app.web.coaching_views import coach_line
from app.web.deps import BrokerDep, LiveDep, TemplatesDep
from app.web.present import chart_point, header, live_page, outcome, proposal, readings, recent
from app.web.schemas import (
    ProposalEventOut,
    ProposalOut,
    SessionOut,
    SnapshotOut,
    StatusEventOut,
    StepEventOut,
    StepOut,
)

#: How long a browser waits before it reconnects (ms).
RETRY_MS = 1000

router = APIRouter(tags=["events"], dependencies=[Depends(api_user), allow(Permission.SUPERVISE)])
#: The live page's stream: signed in through the page (a redirect to /login, not a 401).
page_router = APIRouter(
    include_in_schema=False, dependencies=[Depends(page_user), allow(Permission.SUPERVISE)]
)


async def existing_session(session_id: str, live: LiveDep) -> SessionInfo:
    """The session, or 404 before the stream starts."""
    return await run_in_threadpool(live.get, session_id)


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


def encode(event: Event) -> ServerSentEvent:
    """One live event as SSE (JSON data, the kind as the event name, ``seq`` as the id).

    Serialised once per event, however many streams follow the session (pydantic's
    ``model_dump_json``, not FastAPI's generic encoder, which costs ten times more on the loop).
    """
    cached = event.encoded.get("sse")
    if cached is not None:
        return cached
    body: BaseModel
    if event.kind in ("step", "exclusion"):
        record, info = event.data
        body = StepEventOut(
            seq=event.seq, step=StepOut.model_validate(record), session=SessionOut.model_validate(info)
        )
    elif event.kind == "proposal":
        body = ProposalEventOut(seq=event.seq, proposal=ProposalOut.model_validate(event.data))
    else:
        body = StatusEventOut(seq=event.seq, session=SessionOut.model_validate(event.data))
    sse = ServerSentEvent(event=event.kind, raw_data=body.model_dump_json(), id=str(event.seq))
    event.encoded["sse"] = sse
    return sse


def json_snapshot(snap: Snapshot, _env: Environment | None = None) -> list[ServerSentEvent]:
    """The first event of a script's stream."""
    body = SnapshotOut.model_validate(snap).model_dump_json()
    return [ServerSentEvent(event="snapshot", raw_data=body, id=str(snap.seq), retry=RETRY_MS)]


def json_events(event: Event, _env: Environment | None = None) -> list[ServerSentEvent]:
    """A live event for a script's stream."""
    return [encode(event)]


# == HTML fragments, for the live page =============================================================


Part = tuple[str, str, dict[str, Any]]
"""An SSE event of the page: its name, the template that renders it ("" for plain text) and its context."""

#: The last event of a page's stream when the server stops (the page says so and reconnects).
STOPPING = ServerSentEvent(event="stopping", raw_data="stopping")


def _fragments(env: Environment | None, seq: int, parts: Iterable[Part]) -> list[ServerSentEvent]:
    assert env is not None, "the page's fragments need the templates"
    out = []
    for name, template, ctx in parts:
        html = env.get_template(template).render(ctx) if template else str(ctx["text"])
        out.append(ServerSentEvent(event=name, raw_data=html.strip(), id=str(seq)))
    return out


def _said(text: str) -> dict[str, Any]:
    return {"text": str(escape(text))}


def page_snapshot(snap: Snapshot, env: Environment | None) -> list[ServerSentEvent]:
    """The first events of a page's stream: every part of the page, and the charts' history."""
    views = live_page(snap)
    parts: list[Part] = [
        ("header", "_header.html", views),
        ("proposal", "_proposal.html", views),
        ("child", "_gauges.html", views),
        ("outcome", "_outcome.html", views),
        ("recent", "_recent.html", views),
    ]
    if views["p"] is not None:
        parts.append(("say-proposal", "", _said(views["p"].announcement)))
    history = {"server_time": snap.server_time.isoformat(), "steps": [chart_point(s) for s in snap.history]}
    parts.append(("history", "", {"text": json.dumps(history, separators=(",", ":"))}))
    if views["h"].ended:
        parts.append(("ended", "", {"text": "ended"}))
    events = _fragments(env, snap.seq, parts)
    events[0].retry = RETRY_MS
    return events


def page_events(event: Event, env: Environment | None) -> list[ServerSentEvent]:
    """A live event as the fragments it changes, rendered once for every page that follows it."""
    cached = event.encoded.get("page")
    if cached is not None:
        return list(cached)
    parts: list[Part]
    if event.kind == "step":
        record, info = event.data
        card, coached = outcome(record, info), coach_line(record, info)
        parts = [
            ("header", "_header.html", {"h": header(info)}),
            ("child", "_gauges.html", {"readings": readings(record.state_after, info)}),
            ("outcome", "_outcome.html", {"o": card, "coach": coached}),
            ("recent-item", "_recent_item.html", {"r": recent(record, info), "sid": event.session_id}),
            ("say-outcome", "", _said(card.announcement + (f" {coached.announcement}" if coached else ""))),
            ("point", "", {"text": json.dumps(chart_point(record), separators=(",", ":"))}),
        ]
    elif event.kind == "exclusion":
        record, info = event.data
        item = {"r": recent(record, info), "sid": event.session_id, "oob": True}
        parts = [
            ("header", "_header.html", {"h": header(info)}),
            ("patch", "_recent_item.html", item),  # swapped in place, by its id
            (
                "say-outcome",
                "",
                _said(f"Step {record.step} is marked as a mistake: its learning is taken back."),
            ),
        ]
    elif event.kind == "proposal":
        pending = proposal(event.data, event.session_id)
        ctx = {"sid": event.session_id, "status": "running", "p": pending, "actions": ACTION_NAMES}
        parts = [("proposal", "_proposal.html", ctx), ("say-proposal", "", _said(pending.announcement))]
    else:
        h = header(event.data)
        parts = [("header", "_header.html", {"h": h})]
        if not h.running:  # running again: the proposal event that follows redraws the card
            said = "The session has ended." if h.ended else "Paused: the countdown is stopped."
            parts += [("proposal", "_proposal.html", {"sid": h.id, "status": h.status, "p": None})]
            parts += [("say-proposal", "", _said(said))]
        if h.ended:
            parts.append(("ended", "", {"text": "ended"}))
    rendered = _fragments(env, event.seq, parts)
    event.encoded["page"] = rendered
    return list(rendered)


# == the streams ===================================================================================


async def stream(
    live: LiveService,
    broker: Broker,
    session_id: str,
    *,
    first: Callable[[Snapshot, Environment | None], list[ServerSentEvent]] = json_snapshot,
    each: Callable[[Event, Environment | None], list[ServerSentEvent]] = json_events,
    last: Callable[[], list[ServerSentEvent]] = list,
    env: Environment | None = None,
) -> AsyncIterator[ServerSentEvent]:
    """Snapshot, then every later event, until the client goes or the server stops (then ``last``)."""
    sub = broker.subscribe(session_id)  # before the snapshot, so that nothing falls in between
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
    _session: Annotated[SessionInfo, Depends(existing_session)],
    live: LiveDep,
    broker: BrokerDep,
) -> AsyncIterator[ServerSentEvent]:
    """``text/event-stream``: ``snapshot`` first, then ``step``, ``proposal`` and ``status``."""
    async for event in stream(live, broker, session_id):
        yield event


@page_router.get("/sessions/{session_id}/stream", response_class=EventSourceResponse)
async def page_stream(
    request: Request,
    session_id: str,
    _session: Annotated[SessionInfo, Depends(existing_session)],
    live: LiveDep,
    broker: BrokerDep,
    templates: TemplatesDep,
) -> AsyncIterator[ServerSentEvent]:
    """The live page's stream: HTML fragments named after the parts of the page they replace."""
    state = request.app.state

    def goodbye() -> list[ServerSentEvent]:
        return [STOPPING] if getattr(state, "streams_ending", False) else []

    async for event in stream(
        live, broker, session_id, first=page_snapshot, each=page_events, last=goodbye, env=templates.env
    ):
        yield event
