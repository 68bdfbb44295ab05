"""The live page's fragments: the first paint and the stream print the same parts, in their places."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from typing import Any

from fastapi.sse import ServerSentEvent

from app.domain import Status
from app.live.broker import Event
from app.live.service import LiveService
from app.web.events import page_events, page_snapshot
from tests.web.conftest import TestClient

ROOT = Path(__file__).resolve().parents[2]
HTML_PARTS = ("header", "proposal", "child", "outcome", "recent")


def session(client: TestClient, **body: Any) -> str:
    new = {"learner": "random", "seed": 3, "countdown_s": None, **body}
    return str(client.post("/api/sessions", json=new).json()["id"])


def decide(client: TestClient, sid: str, action: str | None = None) -> None:
    pid = client.get(f"/api/sessions/{sid}/proposal").json()["proposal_id"]
    assert client.post(
        f"/api/sessions/{sid}/decisions", json={"proposal_id": pid, "action": action}
    ).is_success


def live_of(client: TestClient) -> LiveService:
    live: LiveService = client.app.state.services.live  # type: ignore[attr-defined]
    return live


def snapshot_events(client: TestClient, sid: str) -> dict[str, ServerSentEvent]:
    env = client.app.state.templates.env  # type: ignore[attr-defined]
    return {e.event: e for e in page_snapshot(live_of(client).snapshot(sid), env)}


def test_the_first_paint_prints_what_the_streams_snapshot_sends(client: TestClient) -> None:
    sid = session(client, name="Ada <i>one</i>")
    decide(client, sid)
    decide(client, sid, "waving")
    for paused in (False, True):
        if paused:
            assert client.post(f"/api/sessions/{sid}/pause").is_success
        page = client.get(f"/sessions/{sid}").text
        sent = snapshot_events(client, sid)
        assert list(sent)[: len(HTML_PARTS)] == list(HTML_PARTS)
        for name in HTML_PARTS:
            html = sent[name].raw_data
            assert html and html in page, name  # the very same markup, in the page
            assert f'sse-swap="{name}"' in page
    assert "Paused" in sent["proposal"].raw_data and "<i>" not in page and "&lt;i&gt;" in page


def test_a_live_event_redraws_a_part_as_the_snapshot_draws_it(client: TestClient) -> None:
    sid = session(client)
    decide(client, sid, "encouragement")
    live = live_of(client)
    record, info = live.history(sid)[-1], live.get(sid)
    env = client.app.state.templates.env  # type: ignore[attr-defined]
    step = {e.event: e.raw_data for e in page_events(Event(sid, 7, "step", (record, info)), env)}
    proposal = {e.event: e.raw_data for e in page_events(Event(sid, 8, "proposal", live.proposal(sid)), env)}
    after = snapshot_events(client, sid)
    for name in ("header", "child", "outcome"):
        assert step[name] == after[name].raw_data, name
    assert proposal["proposal"] == after["proposal"].raw_data
    assert step["recent-item"] in after["recent"].raw_data


def test_every_part_the_stream_sends_has_its_place_on_the_page(client: TestClient) -> None:
    sid = session(client)
    decide(client, sid)
    live = live_of(client)
    env = client.app.state.templates.env  # type: ignore[attr-defined]
    record, info = live.history(sid)[-1], live.get(sid)
    events = [
        Event(sid, 2, "step", (record, info)),
        Event(sid, 3, "exclusion", (replace(record, excluded=True), info)),
        Event(sid, 4, "proposal", live.proposal(sid)),
        Event(sid, 5, "status", replace(info, status=Status.PAUSED)),
        Event(sid, 6, "status", replace(info, status=Status.ENDED)),
    ]
    names = set(snapshot_events(client, sid))
    for event in events:
        names |= {e.event for e in page_events(event, env) if e.event is not None}
    page = client.get(f"/sessions/{sid}").text
    script = (ROOT / "static" / "live.js").read_text()
    swapped = set(re.findall(r'sse-swap="([^"]+)"', page))
    read = set(re.findall(r'addEventListener\("([a-z-]+)"', script))
    assert names == {
        *HTML_PARTS,
        "recent-item",
        "patch",
        "say-proposal",
        "say-outcome",
        "history",
        "point",
        "ended",
    }
    assert names - swapped - read == {"ended"} and 'sse-close="ended"' in page
    assert {"history", "point"} <= read
