"""The JSON API of a real session's world (``docs/api.md``, "A real session's world"): observations,
the operator's answer, the emergency stop and the people a session is given to, with the observer
role's reach. TestClient, a real SQLite file, a fake clock; no broker (an ``operator`` robot)."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from tests.web.conftest import add_user, bearer

OBSERVED = {"name": "real", "learner": "random", "seed": 4, "source": "observed", "settle_s": 1.0}
OPERATOR = {"kind": "operator", "robot_timeout_s": 30.0}
STATE = {"performance": 0.3, "engagement": 0.8, "motivation": 0.4}


def create(client: TestClient, **settings: Any) -> dict[str, Any]:
    r = client.post("/api/sessions", json={**OBSERVED, **settings})
    assert r.status_code == 201, r.text
    return r.json()


def test_an_observation_makes_the_first_proposal_and_is_kept(client: TestClient) -> None:
    sid = create(client)["id"]
    assert client.get(f"/api/sessions/{sid}/proposal").status_code == 409  # nobody has coded the child
    r = client.post(f"/api/sessions/{sid}/observations", json={**STATE, "coder": "camera-1"})
    assert r.status_code == 201, r.text
    assert r.json()["source"] == "api" and r.json()["coder"] == "camera-1"
    assert client.get(f"/api/sessions/{sid}/proposal").json()["state"] == pytest.approx(STATE)
    kept = client.get(f"/api/sessions/{sid}/observations").json()
    assert [o["state"] for o in kept] == [pytest.approx(STATE)]
    world = client.get(f"/api/sessions/{sid}/world").json()
    assert world["source"] == "observed" and world["latest_observation"]["coder"] == "camera-1"


@pytest.mark.parametrize(
    "body",
    [
        {**STATE, "performance": 1.5},
        {**STATE, "engagement": -0.1},
        {"performance": 0.3, "engagement": 0.8},
        {**STATE, "mood": 0.5},
        {**STATE, "motivation": "high"},
        {**STATE, "coder": ""},
    ],
)
def test_a_bad_observation_is_422_and_nothing_is_stored(client: TestClient, body: dict[str, Any]) -> None:
    sid = create(client)["id"]
    r = client.post(f"/api/sessions/{sid}/observations", json=body)
    assert r.status_code == 422, r.text
    assert client.get(f"/api/sessions/{sid}/observations").json() == []


def test_observations_of_a_simulated_or_ended_session_are_409(client: TestClient) -> None:
    simulated = create(client, source="simulated")["id"]
    r = client.post(f"/api/sessions/{simulated}/observations", json=STATE)
    assert r.status_code == 409 and "simulated" in r.json()["detail"]
    ended = create(client)["id"]
    client.post(f"/api/sessions/{ended}/end")
    assert client.post(f"/api/sessions/{ended}/observations", json=STATE).status_code == 409
    assert client.get(f"/api/sessions/{ended}/observations").json() == []


def test_the_operator_answers_the_action_out_and_only_that_one(client: TestClient) -> None:
    sid = create(client, robot=OPERATOR)["id"]
    client.post(f"/api/sessions/{sid}/observations", json=STATE)
    proposal = client.get(f"/api/sessions/{sid}/proposal").json()
    decided = client.post(f"/api/sessions/{sid}/decisions", json={"proposal_id": proposal["proposal_id"]})
    assert decided.status_code == 200 and decided.json()["next_proposal"] is None
    out = client.get(f"/api/sessions/{sid}/world").json()["performing"]
    assert out["step"] == 0 and out["delivered"] and out["done_at"] is None
    wrong = client.post(f"/api/sessions/{sid}/done", json={"step": 3, "status": "done"})
    assert wrong.status_code == 409 and "not the action" in wrong.json()["detail"]
    assert client.post(f"/api/sessions/{sid}/done", json={"step": 0, "status": "maybe"}).status_code == 422
    done = client.post(f"/api/sessions/{sid}/done", json={"step": 0, "status": "done"})
    assert done.status_code == 200 and done.json()["robot_status"] == "done"
    client.post(f"/api/sessions/{sid}/observations", json={**STATE, "performance": 0.6})
    step = client.get(f"/api/sessions/{sid}/steps").json()[0]
    assert step["robot_status"] == "done" and step["state_source"] == "api"
    assert step["state_after"]["performance"] == pytest.approx(0.6)
    assert client.get(f"/api/sessions/{sid}/proposal").json()["step"] == 1


def test_the_emergency_stop_pauses_and_says_who(client: TestClient) -> None:
    sid = create(client, source="simulated", robot=OPERATOR)["id"]
    r = client.post(f"/api/sessions/{sid}/stop")
    assert r.status_code == 200 and r.json()["status"] == "paused"
    notice = r.json()["attention"]["notices"][-1]
    assert notice["kind"] == "stopped" and "tester" in notice["message"]
    client.post(f"/api/sessions/{sid}/end")
    assert client.post(f"/api/sessions/{sid}/stop").status_code == 409


def test_an_observer_reaches_only_what_they_were_given(client: TestClient, settings: Settings) -> None:
    olu = bearer(add_user(settings, "olu", "observer"))
    sid = create(client)["id"]
    other = create(client)["id"]
    assert client.put(f"/api/sessions/{sid}/observers", json={"observers": ["nobody"]}).status_code == 422
    given = client.put(f"/api/sessions/{sid}/observers", json={"observers": ["olu"]})
    assert given.status_code == 200 and given.json()["observers"] == ["olu"]
    r = client.post(f"/api/sessions/{sid}/observations", json=STATE, headers=olu)
    assert r.status_code == 201 and r.json()["coder"] == "olu"
    assert client.get(f"/api/sessions/{sid}/world", headers=olu).status_code == 200
    assert client.post(f"/api/sessions/{other}/observations", json=STATE, headers=olu).status_code == 404
    # The supervisor's routes stay the owner's: the session is not theirs to see there (404).
    assert client.get(f"/api/sessions/{sid}/proposal", headers=olu).status_code == 404
    assert client.post(f"/api/sessions/{sid}/pause", headers=olu).status_code == 404
    assert client.post("/api/sessions", json=OBSERVED, headers=olu).status_code == 403
    assert client.post(f"/api/sessions/{sid}/stop", headers=olu).status_code == 200
    client.put(f"/api/sessions/{sid}/observers", json={"observers": []})
    assert client.post(f"/api/sessions/{sid}/observations", json=STATE, headers=olu).status_code == 404


def test_coach_mode_with_an_observed_child_is_refused(client: TestClient) -> None:
    r = client.post("/api/sessions", json={**OBSERVED, "coach": True})
    assert r.status_code == 422 and "coach" in r.json()["detail"]
    assert client.post("/api/sessions", json={**OBSERVED, "robot": {"kind": "mqtt"}}).status_code == 422
