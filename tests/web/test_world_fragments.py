"""The world panel's fragments (the child as observed, the robot's action) and the observer page's,
from a snapshot and from each live event kind, on a real session (SQLite, the live service)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from app.domain import ObservedBy, Status
from app.live.broker import Event
from app.web.events import page_events, page_snapshot
from app.web.fragments import observer_changes
from app.web.observer_pages import observer_events, observer_snapshot
from tests.web.conftest import TestClient
from tests.web.test_fragments import live_of

WORLD = {"source": "observed", "robot": {"kind": "operator"}, "coach": False}


def session(client: TestClient, **body: Any) -> str:
    new = {"learner": "random", "seed": 3, "countdown_s": None, **WORLD, **body}
    r = client.post("/api/sessions", json=new)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def env(client: TestClient) -> Any:
    return client.app.state.templates.env  # type: ignore[attr-defined]


def snapshot(client: TestClient, sid: str) -> dict[str, str]:
    return {e.event: e.raw_data for e in page_snapshot(live_of(client).snapshot(sid), env(client))}


def redrawn(client: TestClient, event: Event) -> dict[str, str]:
    return {e.event: e.raw_data for e in page_events(event, env(client)) if e.event is not None}


def test_before_the_first_observation_the_page_says_it_waits_for_one(client: TestClient) -> None:
    sid = session(client)
    sent = snapshot(client, sid)
    assert "Waiting for the child's first observation." in sent["world-child"]
    assert "Nothing is out in the world." in sent["world-action"]
    assert 'data-state="world"' in sent["proposal"] and "first observation" in sent["proposal"]
    page = client.get(f"/sessions/{sid}").text
    for name in ("world-child", "world-action", "proposal"):
        assert sent[name] in page and f'sse-swap="{name}"' in page, name  # the first paint, the same


def test_an_observation_event_draws_the_child_as_the_snapshot_does(client: TestClient) -> None:
    sid = session(client)
    live = live_of(client)
    seen = live.observe(sid, (0.2, 0.8, 0.65), source=ObservedBy.OBSERVER, coder="olu")
    drawn = redrawn(client, Event(sid, 50, "observation", seen))
    assert list(drawn) == ["world-child"]
    child = drawn["world-child"]
    assert "Coded by <b>olu</b>" in child and ">0.20<" in child and ">0.80<" in child and ">0.65<" in child
    assert f'data-ago="{seen.at.isoformat()}"' in child
    assert child == snapshot(client, sid)["world-child"]


def test_a_performing_event_says_the_robot_has_the_turn_then_done_then_performed(client: TestClient) -> None:
    sid = session(client)
    live = live_of(client)
    live.observe(sid, (0.3, 0.9, 0.9), source=ObservedBy.OBSERVER, coder="olu")
    live.decide(sid, live.proposal(sid).proposal_id, "waving")
    out = live.snapshot(sid).performing
    assert out is not None and out.delivered and not out.done
    drawn = redrawn(client, Event(sid, 60, "performing", out))
    assert "The robot is performing <b>waving</b> · step 0" in drawn["world-action"]
    assert 'id="robot-done"' in drawn["world-action"] and 'id="robot-failed"' in drawn["world-action"]
    assert "The world's turn" in drawn["proposal"] and "The robot proposes" not in drawn["proposal"]
    assert "step 0&#39;s action (waving) is out" in drawn["say-proposal"]
    assert drawn["world-action"] == snapshot(client, sid)["world-action"]
    assert drawn["proposal"] == snapshot(client, sid)["proposal"]

    unsent = redrawn(client, Event(sid, 61, "performing", replace(out, delivered=False)))
    assert "could not be sent" in unsent["world-action"]

    done = live.robot_answered(sid, 0, "done")
    settling = redrawn(client, Event(sid, 62, "performing", done))["world-action"]
    assert "done — waiting for the child to be observed (up to 3 s)" in settling
    assert 'id="robot-done"' not in settling

    live.observe(sid, (0.5, 0.9, 0.9), source=ObservedBy.OBSERVER, coder="olu")
    record, info = live.history(sid)[-1], live.get(sid)
    after = redrawn(client, Event(sid, 63, "performed", (record, info)))
    assert "Nothing is out in the world." in after["world-action"]
    assert "proposal" not in after  # a proposal is pending: its own event draws the card
    assert 'data-state="waiting"' in snapshot(client, sid)["proposal"]  # the next proposal, on the new state


def test_a_running_status_with_no_proposal_says_the_world_has_the_turn(client: TestClient) -> None:
    sid = session(client)
    live = live_of(client)
    info = live.pause(sid)
    paused = redrawn(client, Event(sid, 70, "status", info))
    assert 'data-state="paused"' in paused["proposal"]
    running = redrawn(client, Event(sid, 71, "status", live.resume(sid)))
    assert 'data-state="world"' in running["proposal"] and "first observation" in running["proposal"]


def test_the_stop_notice_reaches_the_session_bar_through_the_status_event(client: TestClient) -> None:
    sid = session(client)
    live = live_of(client)
    info = live.emergency_stop(sid, by="olu")
    assert info.status is Status.PAUSED
    drawn = redrawn(client, Event(sid, 80, "status", info))
    assert "Emergency stop by olu" in drawn["header"] and 'id="emergency-stop"' in drawn["header"]
    ended = redrawn(client, Event(sid, 81, "status", live.end(sid)))
    assert 'id="emergency-stop"' not in ended["header"]


def test_a_simulated_session_has_no_world_panel(client: TestClient) -> None:
    r = client.post("/api/sessions", json={"learner": "random", "seed": 3})
    sid = r.json()["id"]
    assert "world-child" not in snapshot(client, sid)
    assert 'id="world"' not in client.get(f"/sessions/{sid}").text


def test_the_observer_pages_fragments_from_its_snapshot_and_each_event(client: TestClient) -> None:
    sid = session(client)
    live = live_of(client)
    first = {e.event: e.raw_data for e in observer_snapshot(live.snapshot(sid), env(client))}
    assert list(first) == ["observer-bar", "world-child", "world-action"]
    assert 'id="emergency-stop"' in first["observer-bar"] and "pause-toggle" not in first["observer-bar"]
    page = client.get(f"/sessions/{sid}/observe").text
    for name, html in first.items():
        assert html in page and f'sse-swap="{name}"' in page, name

    seen = live.observe(sid, (0.3, 0.9, 0.9), source=ObservedBy.OBSERVER, coder="olu")
    kinds = {"observation": seen, "proposal": live.proposal(sid)}
    live.decide(sid, live.proposal(sid).proposal_id, None)
    kinds["performing"] = live.snapshot(sid).performing
    record, info = live.history(sid)[-1], live.get(sid)
    kinds["step"] = (record, info)
    kinds["status"] = live.pause(sid)
    names = {}
    for n, (kind, data) in enumerate(kinds.items()):
        got = [e.event for e in observer_events(Event(sid, 90 + n, kind, data), env(client))]  # type: ignore[arg-type]
        names[kind] = got
    assert names == {
        "observation": ["world-child"],
        "proposal": ["world-action"],
        "performing": ["world-action"],
        "step": ["observer-bar"],
        "status": ["observer-bar"],
    }
    proposed = observer_changes(Event(sid, 99, "proposal", kinds["proposal"]))
    assert "The robot proposes <b>" in proposed[0].render(env(client))
    ended = [e.event for e in observer_events(Event(sid, 100, "status", live.end(sid)), env(client))]
    assert ended == ["observer-bar", "ended"]
