"""The JSON API contract: every endpoint and every error, on a temporary SQLite file."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import pytest

from app.live.clock import FakeClock
from tests.web.conftest import TestClient, run_due_time_outs

OTHER = {"encouragement": "waving", "waving": "proposition", "proposition": "encouragement"}
SESSION_FIELDS = {
    "id",
    "name",
    "status",
    "step",
    "child",
    "learner",
    "seed",
    "countdown_s",
    "interventions",
    "created_at",
}
PROPOSAL_FIELDS = {"proposal_id", "step", "state", "action", "scores", "confidence", "deadline"}
DECISION_FIELDS = {
    "step",
    "proposal_id",
    "proposed_action",
    "executed_action",
    "decision",
    "intervened",
    "state_after",
    "next_proposal",
}


def create(client: TestClient, **body: Any) -> dict[str, Any]:
    body = {"child": "high", "learner": "random", "seed": 3, **body}
    r = client.post("/api/sessions", json=body)
    assert r.status_code == 201, r.text
    return dict(r.json())


def proposal(client: TestClient, sid: str) -> dict[str, Any]:
    r = client.get(f"/api/sessions/{sid}/proposal")
    assert r.status_code == 200, r.text
    return dict(r.json())


def decide(client: TestClient, sid: str, pid: str, action: str | None) -> Any:
    """A script's decision."""
    return client.post(f"/api/sessions/{sid}/decisions", json={"proposal_id": pid, "action": action})


def steps_of(client: TestClient, sid: str) -> int:
    return int(client.get(f"/api/sessions/{sid}").json()["step"])


# -- sessions ---------------------------------------------------------------------------------


def test_create_session_returns_the_contract(client: TestClient, clock: FakeClock) -> None:
    s = create(client, name="Ada", child="asymmetric", learner="paper", seed=11)
    assert s.keys() >= SESSION_FIELDS
    assert s["name"] == "Ada" and s["status"] == "running" and s["step"] == 0
    assert s["child"]["motivation_threshold"] == 0.9 and s["child"]["engagement_threshold"] == 0.6
    assert (s["learner"], s["seed"], s["countdown_s"], s["interventions"]) == ("paper", 11, 3.0, 0)
    assert s["created_at"].endswith("Z") or "+00:00" in s["created_at"]


def test_create_with_custom_thresholds_and_defaults(client: TestClient) -> None:
    child = {"motivation_threshold": 0.7, "engagement_threshold": 0.5}
    r = client.post("/api/sessions", json={"child": child})
    assert r.status_code == 201
    s = r.json()
    assert s["child"] == {"profile": "custom", "motivation_threshold": 0.7, "engagement_threshold": 0.5}
    assert s["learner"] == "sparc" and isinstance(s["seed"], int) and s["name"]


def test_create_without_countdown(client: TestClient, clock: FakeClock) -> None:
    s = create(client, countdown_s=None)
    assert s["countdown_s"] is None
    assert proposal(client, s["id"])["deadline"] is None
    clock.advance(1000)
    assert proposal(client, s["id"])["step"] == 0


@pytest.mark.parametrize(
    "body",
    [
        {"child": "medium"},
        {"child": {"motivation_threshold": 1.5, "engagement_threshold": 0.5}},
        {"child": {"motivation_threshold": 0.5}},
        {"learner": "genius"},
        {"seed": -1},
        {"seed": "abc"},
        {"countdown_s": 0.1},
        {"countdown_s": 61},
        {"name": ""},
        {"colour": "blue"},
        {"pretrained": "/nonexistent/model.pt", "learner": "paper"},
        # Strict: a number or a string is not a yes/no, nor a string a count (schemathesis found 0.0).
        {"coach": 0.0},
        {"coach": 1},
        {"coach": "true"},
        {"guard": {"window": "5"}},
        {"guard": {"pause_after_timeouts": True}},
        {"guard": {"rubber_stamp_ms": "300"}},
        {"guard": {"rubber_stamp_streak": 2.5}},
    ],
)
def test_create_refuses_bad_bodies(client: TestClient, body: dict[str, Any]) -> None:
    r = client.post("/api/sessions", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["detail"]
    assert client.get("/api/sessions").json() == []


def test_malformed_json_is_422(client: TestClient) -> None:
    r = client.post("/api/sessions", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422 and "detail" in r.json()


def test_too_large_a_body_is_413(client: TestClient) -> None:
    big = json.dumps({"name": "x" * 100_000})
    r = client.post("/api/sessions", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and "too large" in r.json()["detail"]

    def chunks() -> Any:  # no Content-Length: counted as it arrives
        for _ in range(100):
            yield b" " * 1024

    r = client.post("/api/sessions", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert client.get("/api/sessions").json() == []


def test_list_and_get(client: TestClient) -> None:
    a, b = create(client, name="a"), create(client, name="b")
    listed = client.get("/api/sessions").json()
    assert [s["id"] for s in listed] == [a["id"], b["id"]]
    assert client.get(f"/api/sessions/{a['id']}").json()["name"] == "a"


def test_unknown_session_is_404_everywhere(client: TestClient) -> None:
    for method, path, body in [
        ("GET", "/api/sessions/nope", None),
        ("GET", "/api/sessions/nope/proposal", None),
        ("POST", "/api/sessions/nope/decisions", {"proposal_id": "x", "action": None}),
        ("POST", "/api/sessions/nope/pause", None),
        ("POST", "/api/sessions/nope/resume", None),
        ("POST", "/api/sessions/nope/end", None),
        ("GET", "/api/sessions/nope/steps", None),
        ("GET", "/api/sessions/nope/events", None),
    ]:
        r = client.request(method, path, json=body)
        assert r.status_code == 404, (path, r.text)
        assert "nope" in r.json()["detail"]


# -- proposals and decisions ------------------------------------------------------------------


def test_proposal_contract(client: TestClient, clock: FakeClock) -> None:
    sid = create(client)["id"]
    p = proposal(client, sid)
    assert p.keys() >= PROPOSAL_FIELDS
    assert set(p["state"]) == {"performance", "engagement", "motivation"}
    assert set(p["scores"]) == {"encouragement", "waving", "proposition"}
    assert p["action"] in p["scores"] and 0 <= p["confidence"] <= 1 and p["step"] == 0
    assert p["deadline"] is not None
    assert client.get(f"/api/sessions/{sid}").json()["pending_proposal_id"] == p["proposal_id"]


def test_accept_override_and_the_next_proposal(client: TestClient) -> None:
    sid = create(client)["id"]
    p = proposal(client, sid)
    r = decide(client, sid, p["proposal_id"], None)
    assert r.status_code == 200
    d = r.json()
    assert d.keys() >= DECISION_FIELDS
    assert (d["decision"], d["intervened"], d["executed_action"]) == ("accepted", False, p["action"])
    nxt = d["next_proposal"]
    assert nxt["step"] == 1 and nxt == proposal(client, sid)
    r = decide(client, sid, nxt["proposal_id"], OTHER[nxt["action"]])
    d = r.json()
    assert (d["decision"], d["intervened"]) == ("overridden", True)
    assert d["executed_action"] == OTHER[nxt["action"]]
    s = client.get(f"/api/sessions/{sid}").json()
    assert (s["step"], s["interventions"]) == (2, 1)


def test_identical_repeat_is_200_with_the_same_body(client: TestClient) -> None:
    sid = create(client)["id"]
    p = proposal(client, sid)
    first = decide(client, sid, p["proposal_id"], OTHER[p["action"]])
    again = decide(client, sid, p["proposal_id"], OTHER[p["action"]])
    assert again.status_code == 200 and again.json() == first.json()
    assert steps_of(client, sid) == 1


def test_different_decision_on_a_decided_proposal_is_409(client: TestClient) -> None:
    sid = create(client)["id"]
    p = proposal(client, sid)
    decide(client, sid, p["proposal_id"], None)
    r = decide(client, sid, p["proposal_id"], OTHER[p["action"]])
    assert r.status_code == 409 and "already decided" in r.json()["detail"]
    assert steps_of(client, sid) == 1


def test_timeout_with_a_fake_clock(client: TestClient, clock: FakeClock) -> None:
    sid = create(client)["id"]
    p = proposal(client, sid)
    clock.advance(3.01)
    run_due_time_outs(client)
    nxt = proposal(client, sid)
    assert nxt["step"] == 1 and nxt["proposal_id"] != p["proposal_id"]
    r = decide(client, sid, p["proposal_id"], None)
    assert r.status_code == 409 and "timed out" in r.json()["detail"]
    log = client.get(f"/api/sessions/{sid}/steps").json()
    assert [s["decision"] for s in log] == ["timed_out"] and log[0]["intervened"] is False
    assert log[0]["executed_action"] == p["action"]


@pytest.mark.parametrize(
    "body",
    [
        {"proposal_id": "PID", "action": "dance"},
        {"action": None},
        {"proposal_id": "", "action": None},
        {"proposal_id": "PID", "action": 1},
        {"proposal_id": "PID", "action": None, "extra": 1},
    ],
)
def test_malformed_decisions_are_422(client: TestClient, body: dict[str, Any]) -> None:
    sid = create(client)["id"]
    pid = proposal(client, sid)["proposal_id"]
    if "proposal_id" in body and body["proposal_id"] == "PID":
        body["proposal_id"] = pid
    r = client.post(f"/api/sessions/{sid}/decisions", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["detail"]
    assert steps_of(client, sid) == 0


def test_stale_or_unknown_proposal_is_409(client: TestClient) -> None:
    sid = create(client)["id"]
    r = decide(client, sid, f"{sid}:7", None)
    assert r.status_code == 409 and "not pending" in r.json()["detail"]
    assert steps_of(client, sid) == 0


def test_pause_resume_end(client: TestClient, clock: FakeClock) -> None:
    sid = create(client)["id"]
    pid = proposal(client, sid)["proposal_id"]
    r = client.post(f"/api/sessions/{sid}/pause")
    assert r.status_code == 200 and r.json()["status"] == "paused"
    r = client.get(f"/api/sessions/{sid}/proposal")
    assert r.status_code == 409 and "paused" in r.json()["detail"]
    assert decide(client, sid, pid, None).status_code == 409
    clock.advance(10)
    r = client.post(f"/api/sessions/{sid}/resume")
    assert r.status_code == 200 and r.json()["status"] == "running" and r.json()["step"] == 0
    assert proposal(client, sid)["proposal_id"] == pid
    r = client.post(f"/api/sessions/{sid}/end")
    assert r.status_code == 200 and r.json()["status"] == "ended" and r.json()["ended_at"]
    assert client.get(f"/api/sessions/{sid}/proposal").status_code == 409
    assert decide(client, sid, pid, None).status_code == 409
    for verb in ("pause", "resume"):
        r = client.post(f"/api/sessions/{sid}/{verb}")
        assert r.status_code == 409 and "ended" in r.json()["detail"]
    assert client.post(f"/api/sessions/{sid}/end").status_code == 200


# -- the step log -----------------------------------------------------------------------------


def run_steps(client: TestClient, sid: str, n: int) -> None:
    for i in range(n):
        p = proposal(client, sid)
        assert decide(client, sid, p["proposal_id"], None if i % 3 else OTHER[p["action"]]).status_code == 200


def test_steps_json(client: TestClient) -> None:
    sid = create(client)["id"]
    run_steps(client, sid, 6)
    log = client.get(f"/api/sessions/{sid}/steps").json()
    assert [s["step"] for s in log] == list(range(6))
    assert log[-1]["interventions"] == 2
    assert sum(log[-1]["proposed_counts"].values()) == 6


def test_steps_exports(client: TestClient) -> None:
    sid = create(client)["id"]
    run_steps(client, sid, 4)
    r = client.get(f"/api/sessions/{sid}/steps?format=csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert len(list(csv.DictReader(io.StringIO(r.text)))) == 4
    r = client.get(f"/api/sessions/{sid}/steps?format=jsonl")
    assert r.status_code == 200 and len(r.text.strip().splitlines()) == 4
    r = client.get(f"/api/sessions/{sid}/steps?format=parquet")
    assert r.status_code == 200 and r.content[:4] == b"PAR1"
    assert "attachment" in r.headers["content-disposition"]


def test_steps_unknown_format_is_422(client: TestClient) -> None:
    sid = create(client)["id"]
    assert client.get(f"/api/sessions/{sid}/steps?format=xlsx").status_code == 422


def test_openapi_docs(client: TestClient) -> None:
    page = client.get("/docs")
    assert page.status_code == 200 and "/static/swagger/swagger-ui-bundle.js" in page.text
    assert "cdn" not in page.text.lower()
    assert client.get("/static/swagger/swagger-ui-bundle.js").status_code == 200
    paths = client.get("/openapi.json").json()["paths"]
    for path in ("/api/sessions", "/api/sessions/{session_id}/decisions", "/api/sessions/{session_id}/steps"):
        assert path in paths


def test_create_from_a_pretrained_model(client: TestClient, settings: Any) -> None:
    import numpy as np

    from app.learner import make_learner
    from app.sessions.model_files import save_model

    learner = make_learner("paper", seed=5)
    obs = np.array([0.3, 0.9, 0.2], dtype="float32")
    for _ in range(50):
        learner.learn(obs, 0)  # low motivation: encouragement
    save_model(learner, Path(settings.models_dir) / "model.sparc")  # models are chosen by name
    assert client.get("/api/models").json() == {"models": ["model.sparc"]}
    s = create(client, learner="paper", pretrained="model.sparc", seed=9)
    assert s["pretrained"] == "model.sparc"
    assert proposal(client, s["id"])["scores"]  # the session runs from the model
    r = client.post("/api/sessions", json={"learner": "sparc", "pretrained": "model.sparc"})
    assert r.status_code == 422 and "paper" in r.json()["detail"]


def test_create_a_session_whose_child_changes(client: TestClient) -> None:
    s = create(client, child="low", change_at=500, change_to="high")
    assert (s["change_at"], s["change_to"]) == (500, "high")
    assert create(client)["change_at"] is None
    for body, words in [
        ({"change_at": 500}, "change_at and change_to go together"),
        ({"change_at": 5, "change_to": "custom"}, "one of the paper's children"),
    ]:
        r = client.post("/api/sessions", json=body)
        assert r.status_code in (400, 422) and words in r.text
    r = client.post("/api/sessions", json={"change_at": 0, "change_to": "low"})
    assert r.status_code == 422


def test_create_a_session_whose_child_drifts_or_is_seen_through_noise(client: TestClient) -> None:
    s = create(client, child="high", drift=0.2, drift_steps=300, observation_noise=0.05, learner="random")
    assert (s["drift"], s["drift_steps"], s["observation_noise"]) == (0.2, 300, 0.05)
    plain = create(client)
    assert (plain["drift"], plain["drift_steps"], plain["observation_noise"]) == (None, 1000, 0.0)
    before = client.get("/api/sessions").json()
    for body, field in [
        ({"drift": 2.0}, "drift"),
        ({"drift": "0.2"}, "drift"),
        ({"drift_steps": 0}, "drift_steps"),
        ({"observation_noise": 0.9}, "observation_noise"),
    ]:
        r = client.post("/api/sessions", json=body)
        assert r.status_code == 422 and field in r.text, (body, r.text)
    assert client.get("/api/sessions").json() == before  # nothing was created
