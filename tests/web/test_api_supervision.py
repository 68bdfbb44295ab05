"""The JSON API of supervision: policies, windows and warnings, attention, exclusions (docs/api.md)."""

from __future__ import annotations

import json
from typing import Any

import pytest

from app.live.broker import Event
from app.live.clock import FakeClock
from app.web.events import encode
from tests.web.conftest import TestClient, run_due_time_outs
from tests.web.test_api import OTHER, create, decide, proposal

POLICY = {"countdown_policy": "scaled", "countdown_min_s": 2.0, "countdown_max_s": 12.0, "confirm_below": 0.2}


def test_a_session_takes_and_shows_its_policy_and_guard(client: TestClient) -> None:
    s = create(client, learner="sparc", **POLICY, guard={"pause_after_timeouts": 4})
    assert {k: s[k] for k in POLICY} == POLICY
    assert s["guard"] == {
        "window": 20,
        "pause_after_timeouts": 4,
        "rubber_stamp_ms": 300.0,
        "rubber_stamp_streak": 5,
        "ask_above_refusal": None,
    }
    assert s["attention"] == {
        "proposals": 0,
        "refusal_rate": 0.0,
        "good_refused": 0,
        "rubber_stamps": 0,
        "rubber_stamp_streak": 0,
        "consecutive_timeouts": 0,
        "asking": False,
        "notices": [],
    }
    assert client.get(f"/api/sessions/{s['id']}").json()["countdown_policy"] == "scaled"
    (listed,) = client.get("/api/sessions").json()
    assert listed["attention"] == s["attention"] and listed["guard"] == s["guard"]


def test_the_defaults_are_todays_behaviour(client: TestClient) -> None:
    s = create(client)
    assert (s["countdown_policy"], s["countdown_s"], s["confirm_below"]) == ("fixed", 3.0, 0.0)
    p = proposal(client, s["id"])
    assert (p["window_s"], p["countdown_s"], p["requires_confirmation"], p["warnings"]) == (
        3.0,
        3.0,
        False,
        [],
    )


@pytest.mark.parametrize(
    ("body", "where"),
    [
        ({"countdown_policy": "adaptive"}, "countdown_policy"),
        ({"countdown_min_s": 0.1}, "countdown_min_s"),
        ({"countdown_max_s": 61}, "countdown_max_s"),
        (
            {"countdown_min_s": 9, "countdown_max_s": 4},
            "countdown_min_s (9.0) must not be more than countdown_max_s",
        ),
        ({"confirm_below": 1.5}, "confirm_below"),
        ({"confirm_below": -0.1}, "confirm_below"),
        ({"guard": {"windwo": 3}}, "windwo"),
        ({"guard": {"pause_after_timeouts": -1}}, "pause_after_timeouts"),
        ({"guard": {"ask_above_refusal": 2}}, "ask_above_refusal"),
    ],
)
def test_bad_policy_settings_are_422_and_say_which(
    client: TestClient, body: dict[str, Any], where: str
) -> None:
    before = len(client.get("/api/sessions").json())
    r = client.post("/api/sessions", json={"learner": "random", **body})
    assert r.status_code == 422 and where in r.text
    assert len(client.get("/api/sessions").json()) == before  # nothing was created


def test_the_openapi_schema_has_the_bounds(client: TestClient) -> None:
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    create_props = schemas["SessionCreate"]["properties"]
    for name in ("countdown_min_s", "countdown_max_s"):
        assert (create_props[name]["minimum"], create_props[name]["maximum"]) == (0.5, 60.0)
    assert (create_props["confirm_below"]["minimum"], create_props["confirm_below"]["maximum"]) == (0.0, 1.0)
    assert create_props["countdown_policy"]["$ref"].endswith("CountdownPolicy")
    assert schemas["CountdownPolicy"]["enum"] == ["fixed", "scaled"]
    guard = schemas["GuardSettings"]["properties"]
    assert guard["pause_after_timeouts"]["minimum"] == 0 and guard["window"]["minimum"] == 1
    assert {"window_s", "requires_confirmation", "warnings"} <= set(schemas["ProposalOut"]["properties"])
    assert {"excluded", "exclusion_reason", "window_s"} <= set(schemas["StepOut"]["properties"])
    path = "/api/sessions/{session_id}/steps/{step}/exclude"
    assert "post" in client.get("/openapi.json").json()["paths"][path]


def test_every_setting_of_a_new_session_says_its_bounds_and_what_it_is(client: TestClient) -> None:
    # The settings are SessionSpec's fields (issue 28): one added there comes here with its bound
    # and its docstring, or this fails.
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    numbers = []
    for model in ("SessionCreate", "GuardSettings", "ChildThresholds"):
        for name, prop in schemas[model]["properties"].items():
            for option in prop.get("anyOf", [prop]):
                if option.get("type") in ("number", "integer"):
                    numbers.append(name)
                    assert {"minimum", "exclusiveMinimum"} & set(option), f"{model}.{name}: no lower bound"
                    assert {"maximum", "exclusiveMaximum"} & set(option), f"{model}.{name}: no upper bound"
    assert {"seed", "countdown_s", "confirm_below", "window", "motivation_threshold"} <= set(numbers)
    for name, prop in schemas["SessionCreate"]["properties"].items():
        assert prop.get("description"), f"SessionCreate.{name} says nothing of what it is"
    # And each number of the body is strict: its text is refused, naming it, and nothing is made.
    body = schemas["SessionCreate"]["properties"]
    for name in (n for n in numbers if n in body):
        r = client.post("/api/sessions", json={"learner": "random", name: "1"})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"][:2] == ["body", name], name
    assert client.get("/api/sessions").json() == []


def test_a_proposal_that_requires_confirmation_has_no_deadline(client: TestClient, clock: FakeClock) -> None:
    s = create(client, confirm_below=0.5)  # the random learner is 1/3 sure
    p = proposal(client, s["id"])
    assert p["requires_confirmation"] and p["window_s"] is None and p["deadline"] is None
    clock.advance(30)
    assert proposal(client, s["id"])["step"] == 0
    out = decide(client, s["id"], p["proposal_id"], None).json()
    assert out["requires_confirmation"] and out["window_s"] is None and out["decision"] == "accepted"


def test_scaled_windows_are_given_per_proposal(client: TestClient) -> None:
    s = create(client, learner="sparc", **{**POLICY, "confirm_below": 0.0})
    p = proposal(client, s["id"])
    assert 2.0 <= p["window_s"] <= 12.0 and p["countdown_s"] == p["window_s"]
    out = decide(client, s["id"], p["proposal_id"], None).json()
    assert out["window_s"] == p["window_s"]
    assert client.get(f"/api/sessions/{s['id']}/steps").json()[0]["window_s"] == p["window_s"]


def test_attention_shows_the_guard_at_work(client: TestClient, clock: FakeClock) -> None:
    s = create(client, guard={"pause_after_timeouts": 2})
    sid = s["id"]
    p = proposal(client, sid)
    client.post(
        f"/api/sessions/{sid}/decisions", json={"proposal_id": p["proposal_id"], "response_time_ms": 90}
    )
    a = client.get(f"/api/sessions/{sid}").json()["attention"]
    assert (a["proposals"], a["rubber_stamps"], a["rubber_stamp_streak"]) == (1, 1, 1)
    for _ in range(2):
        proposal(client, sid)  # the script is there: it has each proposal (nothing runs unattended)
        clock.advance(3.0)
        run_due_time_outs(client)
    s = client.get(f"/api/sessions/{sid}").json()
    assert s["status"] == "paused" and s["attention"]["consecutive_timeouts"] == 2
    assert [n["kind"] for n in s["attention"]["notices"]] == ["unsupervised"]
    assert s["attention"]["notices"][0]["step"] == 2
    assert client.post(f"/api/sessions/{sid}/resume").json()["attention"]["notices"] == []
    client.post(f"/api/sessions/{sid}/end")
    assert client.get(f"/api/sessions/{sid}").json()["attention"] is None  # not live any more


def test_exclude_a_step(client: TestClient) -> None:
    s = create(client, learner="sparc")
    sid = s["id"]
    for _ in range(3):
        p = proposal(client, sid)
        decide(client, sid, p["proposal_id"], OTHER[p["action"]])
    url = f"/api/sessions/{sid}/steps/1/exclude"
    r = client.post(url, json={"reason": "wrong key"})
    assert r.status_code == 200, r.text
    body = r.json()
    assert (body["step"], body["excluded"], body["exclusion_reason"], body["learner_forgets"]) == (
        1,
        True,
        "wrong key",
        True,
    )
    assert body["excluded_at"] and body["decision"] == "overridden"
    again = client.post(url, json={"reason": "other"})
    assert again.status_code == 200 and again.json() == body  # idempotent
    listed = client.get(f"/api/sessions/{sid}/steps").json()
    assert [x["excluded"] for x in listed] == [False, True, False]
    csv_text = client.get(f"/api/sessions/{sid}/steps?format=csv").text
    assert "excluded" in csv_text.splitlines()[0] and "wrong key" in csv_text


def test_exclude_errors_say_what_is_wrong(client: TestClient) -> None:
    sid = create(client)["id"]
    decide(client, sid, proposal(client, sid)["proposal_id"], None)
    r = client.post(f"/api/sessions/{sid}/steps/1/exclude", json={"reason": "r"})
    assert r.status_code == 409 and "step 1 is the pending proposal: it has not run yet" in r.json()["detail"]
    r = client.post(f"/api/sessions/{sid}/steps/7/exclude", json={"reason": "r"})
    assert r.status_code == 404 and "has no step 7: it has run steps 0 to 0" in r.json()["detail"]
    r = client.post("/api/sessions/nope/steps/0/exclude", json={"reason": "r"})
    assert r.status_code == 404 and "no session with id 'nope'" in r.json()["detail"]
    for body in ({}, {"reason": ""}, {"reason": "x" * 501}, {"reason": "r", "extra": 1}):
        assert client.post(f"/api/sessions/{sid}/steps/0/exclude", json=body).status_code == 422
    assert client.post(f"/api/sessions/{sid}/steps/-1/exclude", json={"reason": "r"}).status_code == 422
    assert client.post(f"/api/sessions/{sid}/steps/0/exclude", json={"reason": "   "}).status_code == 422
    assert not any(x["excluded"] for x in client.get(f"/api/sessions/{sid}/steps").json())


def test_a_paper_session_stores_the_exclusion_but_cannot_forget(client: TestClient) -> None:
    sid = create(client, learner="paper")["id"]
    decide(client, sid, proposal(client, sid)["proposal_id"], None)
    body = client.post(f"/api/sessions/{sid}/steps/0/exclude", json={"reason": "r"}).json()
    assert body["excluded"] and not body["learner_forgets"]


def test_the_event_stream_carries_the_new_fields(client: TestClient) -> None:
    live = client.app.state.services.live  # type: ignore[attr-defined]
    sid = create(client)["id"]
    decide(client, sid, proposal(client, sid)["proposal_id"], None)
    outcome = live.exclude(sid, 0, "slip")
    sse = encode(Event(sid, 99, "exclusion", (outcome.step, live.get(sid))))
    data = json.loads(sse.raw_data)
    assert sse.event == "exclusion" and data["step"]["excluded"] and "attention" in data["session"]


def test_warnings_on_the_wire(client: TestClient) -> None:
    sid = create(client, seed=5)["id"]
    seen: list[dict[str, Any]] = []
    for _ in range(120):
        p = proposal(client, sid)
        seen += p["warnings"]
        out = decide(client, sid, p["proposal_id"], OTHER[p["action"]]).json()
        assert out["next_proposal"]["warnings"] == proposal(client, sid)["warnings"]
    assert seen and set(seen[0]) == {"step", "session_id", "reason", "distance"}
    assert {w["reason"] for w in seen} <= {"overridden", "performance fell"} and seen[0]["session_id"] == sid
