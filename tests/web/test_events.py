"""Server-sent events over a real server: snapshot first, then steps and proposals in order; the
live page's stream of fragments; a clean end of every stream when the server stops."""

from __future__ import annotations

import json
import os
import queue
import threading
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import httpx
import pytest

from app.client import SupervisorClient
from app.config import Settings
from app.domain import Action
from app.live.session import PendingProposal
from app.server import ServerThread
from app.web.views import environment
from tests.web.conftest import add_user, bearer
from tests.web.server_log import uvicorn_warnings


def follow(url: str, sid: str, out: queue.Queue[tuple[str, dict[str, Any]]], stop: threading.Event) -> None:
    """Read a session's stream into ``out`` until ``stop`` or the server goes."""
    try:
        with (
            httpx.Client(base_url=url, timeout=None, headers=bearer(os.environ["SPARC_TOKEN"])) as http,
            http.stream("GET", f"/api/sessions/{sid}/events") as r,
        ):
            out.put(("content-type", {"value": r.headers["content-type"]}))
            event = ""
            for line in r.iter_lines():
                if line.startswith("event:"):
                    event = line[6:].strip()
                elif line.startswith("data:"):
                    out.put((event, json.loads(line[5:])))
                if stop.is_set():
                    return
    except httpx.HTTPError:  # the server stopped under the stream
        return


def stream(url: str, sid: str) -> Iterator[tuple[str, dict[str, Any]]]:
    out: queue.Queue[tuple[str, dict[str, Any]]] = queue.Queue()
    stop = threading.Event()
    threading.Thread(target=follow, args=(url, sid, out, stop), daemon=True).start()
    kind, header = out.get(timeout=10)
    assert kind == "content-type" and header["value"].startswith("text/event-stream")
    try:
        while True:
            yield out.get(timeout=10)
    finally:
        stop.set()


def test_snapshot_first_then_events(live_server: ServerThread) -> None:
    with SupervisorClient(live_server.url) as api:
        sid = api.create_session(child="high", learner="random", seed=1, countdown_s=None)["id"]
        p = api.proposal(sid)
        api.decide(sid, p["proposal_id"], None)
        events = stream(live_server.url, sid)
        kind, snap = next(events)
        assert kind == "snapshot"
        assert snap["proposal"]["proposal_id"] == f"{sid}:1" and snap["proposal"]["deadline"] is None
        assert [s["step"] for s in snap["history"]] == [0] and snap["session"]["step"] == 1
        api.decide(sid, f"{sid}:1", "waving")
        kind, step = next(events)
        assert kind == "step" and step["step"]["step"] == 1 and step["step"]["executed_action"] == "waving"
        assert step["session"]["step"] == 2
        kind, prop = next(events)
        assert kind == "proposal" and prop["proposal"]["proposal_id"] == f"{sid}:2"
        assert prop["seq"] == step["seq"] + 1
        api.pause(sid)
        kind, status = next(events)
        assert kind == "status" and status["session"]["status"] == "paused"
        events.close()


def test_two_streams_see_the_same_proposal_and_the_first_decision(live_server: ServerThread) -> None:
    with SupervisorClient(live_server.url) as api:
        sid = api.create_session(child="low", learner="random", seed=2, countdown_s=30)["id"]
        a, b = stream(live_server.url, sid), stream(live_server.url, sid)
        (_, snap_a), (_, snap_b) = next(a), next(b)
        assert snap_a["proposal"] == snap_b["proposal"]
        pid = snap_a["proposal"]["proposal_id"]
        api.decide(sid, pid, "encouragement")
        for s in (a, b):
            kind, step = next(s)
            assert kind == "step" and step["step"]["proposal_id"] == pid
        a.close()
        b.close()


def test_reconnect_gets_the_same_proposal_and_deadline(live_server: ServerThread) -> None:
    with SupervisorClient(live_server.url) as api:
        sid = api.create_session(child="high", learner="random", seed=3, countdown_s=20)["id"]
        first = stream(live_server.url, sid)
        _, snap1 = next(first)
        first.close()
        again = stream(live_server.url, sid)
        _, snap2 = next(again)
        again.close()
        assert snap1["proposal"]["proposal_id"] == snap2["proposal"]["proposal_id"]
        assert snap1["proposal"]["deadline"] == snap2["proposal"]["deadline"]


def test_time_outs_reach_the_stream(live_server: ServerThread) -> None:
    with SupervisorClient(live_server.url) as api:
        # A window long enough for the stream to be open before it runs out, on a loaded machine
        # too (with 0.5 s a late stream saw the first time-out in its snapshot, and nobody was
        # there for the second proposal: it paused, as it should, and no step event came).
        sid = api.create_session(child="high", learner="random", seed=4, countdown_s=2.0)["id"]
        events = stream(live_server.url, sid)
        next(events)
        kind, step = next(events)
        assert kind == "step" and step["step"]["decision"] == "timed_out"
        events.close()


def test_shutdown_ends_open_streams_cleanly(settings: Settings, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SPARC_TOKEN", add_user(settings, "tester"))
    server = ServerThread(settings).start()
    with uvicorn_warnings() as log:
        with SupervisorClient(server.url) as api:
            sid = api.create_session(learner="random", seed=5)["id"]
        streams = [stream(server.url, sid) for _ in range(3)]
        for s in streams:
            assert next(s)[0] == "snapshot"
        page = page_stream(server.url, sid)
        assert next(page)[0] == "header"
        server.stop()
        assert not server.thread.is_alive()
        # The page is told, then its stream ends; no stream was cut off by a timeout.
        assert [name for name, _ in page][-1] == "stopping"
        for s in streams:
            s.close()
    assert log == []  # not "Cancel 4 running task(s), timeout graceful shutdown exceeded"


def page_stream(url: str, sid: str) -> Iterator[tuple[str, str]]:
    """The live page's stream, as (event name, data) until it ends."""
    headers = bearer(os.environ["SPARC_TOKEN"])
    with (
        httpx.Client(base_url=url, timeout=10, headers=headers) as http,
        http.stream("GET", f"/sessions/{sid}/stream") as r,
    ):
        assert r.headers["content-type"].startswith("text/event-stream")
        name, data = "", []
        for line in r.iter_lines():
            if line.startswith("event:"):
                name = line[6:].strip()
            elif line.startswith("data:"):
                data.append(line[6:] if line.startswith("data: ") else line[5:])
            elif not line and name:
                yield name, "\n".join(data)
                name, data = "", []


SNAPSHOT = ["header", "proposal", "child", "outcome", "recent", "say-proposal", "history"]


def test_the_page_stream_pushes_fragments_by_name(live_server: ServerThread) -> None:
    with SupervisorClient(live_server.url) as api:
        sid = api.create_session(child="high", learner="random", seed=6, countdown_s=None)["id"]
        events = page_stream(live_server.url, sid)
        first = [next(events) for _ in SNAPSHOT]
        assert [name for name, _ in first] == SNAPSHOT
        parts = dict(first)
        assert f'data-proposal-id="{sid}:0"' in parts["proposal"] and 'id="accept"' in parts["proposal"]
        assert "No countdown: the robot waits for your decision." in parts["proposal"]
        assert json.loads(parts["history"])["steps"] == []
        api.decide(sid, f"{sid}:0", "waving")
        step = [next(events) for _ in range(6)]
        assert [n for n, _ in step] == ["header", "child", "outcome", "recent-item", "say-outcome", "point"]
        assert "Step 0. " in dict(step)["outcome"] and json.loads(dict(step)["point"])["step"] == 0
        proposal = [next(events) for _ in range(2)]
        assert [n for n, _ in proposal] == ["proposal", "say-proposal"]
        assert f'data-proposal-id="{sid}:1"' in proposal[0][1]
        api.end(sid)
        ended = [next(events) for _ in range(4)]
        assert [n for n, _ in ended] == ["header", "proposal", "say-proposal", "ended"]
        assert "This session has ended" in ended[1][1] and 'id="accept"' not in ended[1][1]
        events.close()


def test_a_page_event_is_rendered_once_for_every_page(live_server: ServerThread) -> None:
    from app.live.broker import Event
    from app.web.events import page_events

    with SupervisorClient(live_server.url) as api:
        sid = api.create_session(child="high", learner="random", seed=7, countdown_s=None)["id"]
        proposal = api.proposal(sid)
    at = datetime(2027, 1, 15, 8, tzinfo=UTC)
    p = PendingProposal(
        proposal["proposal_id"], 0, (0.3, 0.5, 0.6), Action.WAVING, (0.1, 0.9, -0.2), 0.7, at, None, None
    )
    event = Event(sid, 2, "proposal", p)
    env = environment(Path(__file__).resolve().parents[2] / "templates")
    first = page_events(event, env)
    again = page_events(event, env)
    assert [a is b for a, b in zip(first, again, strict=True)] == [True, True]
    assert first[1].raw_data == "Proposes waving, 70 percent sure. It waits for you."


def test_an_event_is_serialised_once_for_every_stream() -> None:
    from app.live.broker import Event
    from app.web.events import encode

    at = datetime(2027, 1, 15, 8, tzinfo=UTC)
    p = PendingProposal("s:1", 1, (0.5, 0.4, 0.3), Action.WAVING, (0.1, 0.2, 0.7), 0.8, at, None, None)
    event = Event("s", 4, "proposal", p)
    first = encode(event)
    assert encode(event) is first  # a second stream gets the same serialisation
    assert first.event == "proposal" and first.id == "4" and first.raw_data is not None
    data = json.loads(first.raw_data)
    assert data["seq"] == 4 and data["proposal"]["proposal_id"] == "s:1"
    assert data["proposal"]["deadline"] is None and data["proposal"]["action"] == "waving"


def _open(http: httpx.Client, path: str) -> httpx.Response:
    """An event stream's response, its head read (the body is left to read or to close)."""
    return http.send(http.build_request("GET", path), stream=True)


def test_streams_are_bounded_per_session_and_per_person(
    settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Hardening finding 4: one trainee opened 2,100 streams on their own session and the server's
    other requests waited seconds behind them. Beyond the bounds a stream is 429 before it starts,
    and a closed stream's place is free again."""
    bounded = settings.model_copy(update={"max_streams_per_session": 2, "max_streams_per_user": 3})
    token = add_user(bounded, "tester")
    monkeypatch.setenv("SPARC_TOKEN", token)
    server = ServerThread(bounded).start()
    opened: list[httpx.Response] = []
    try:
        with SupervisorClient(server.url) as api:
            a = api.create_session(learner="random", seed=1)["id"]
            b = api.create_session(learner="random", seed=2)["id"]
        with httpx.Client(base_url=server.url, timeout=10, headers=bearer(token)) as http:
            for path in (f"/api/sessions/{a}/events", f"/sessions/{a}/stream"):  # the API's and the page's
                opened.append(_open(http, path))
                assert opened[-1].status_code == 200
            third = _open(http, f"/api/sessions/{a}/events")
            assert third.status_code == 429 and "follow this session" in third.read().decode()
            assert third.headers["retry-after"]
            opened.append(_open(http, f"/api/sessions/{b}/events"))
            assert opened[-1].status_code == 200  # another session: the person's third
            fourth = _open(http, f"/api/sessions/{b}/events")
            assert fourth.status_code == 429 and "'tester' has 3 event streams open" in fourth.read().decode()
            assert api_status(http, a) == 200  # the other requests are answered meanwhile
            opened.pop(0).close()  # one tab closed: its place is free once the server sees it go
            deadline = time.monotonic() + 10
            while (again := _open(http, f"/api/sessions/{b}/events")).status_code == 429:
                again.close()
                assert time.monotonic() < deadline, "a closed stream's place was never freed"
                time.sleep(0.05)
            opened.append(again)
    finally:
        for r in opened:
            r.close()
        server.stop()


def api_status(http: httpx.Client, sid: str) -> int:
    return http.get(f"/api/sessions/{sid}").status_code
