"""A study through the API: scripted participants run it end to end; every refusal says why."""

from __future__ import annotations

import io
from typing import Any

import pandas as pd
import pytest

from app.config import Settings
from app.studies.design import from_dict
from tests.web.conftest import TestClient, add_user, bearer

STUDY: dict[str, Any] = {
    "name": "SPARC vs Wizard-of-Oz vs random",
    "protocol": "Supervise the robot. Choose when you disagree.",
    "participants": 4,
    "conditions": [
        {"name": "sparc", "learner": "sparc", "child": "high", "steps": 4, "countdown_s": 3.0},
        {"name": "wizard", "learner": "wizard", "child": "high", "steps": 4},
        {"name": "random", "learner": "random", "child": "high", "steps": 4, "countdown_s": None},
    ],
}
TLX = {"mental": 40, "physical": 5, "temporal": 30, "performance": 80, "effort": 35, "frustration": 10}


@pytest.fixture
def researcher(client: TestClient, settings: Settings) -> dict[str, str]:
    return bearer(add_user(settings, "res", "researcher"))


def run_session(client: TestClient, who: dict[str, str], session: dict[str, Any]) -> list[dict[str, Any]]:
    """Decide every step of a study session (choosing encouragement), until it ends itself."""
    sid, steps = session["id"], []
    for _ in range(session["steps_total"]):
        p = client.get(f"/api/sessions/{sid}/proposal", headers=who).json()
        r = client.post(
            f"/api/sessions/{sid}/decisions",
            json={"proposal_id": p["proposal_id"], "action": "encouragement"},
            headers=who,
        )
        assert r.status_code == 200, r.text
        steps.append(r.json())
    return steps


def test_scripted_participants_run_the_whole_study(
    client: TestClient, settings: Settings, researcher: dict[str, str]
) -> None:
    r = client.post("/api/studies", json=STUDY, headers=researcher)
    assert r.status_code == 201, r.text
    study = r.json()
    sid, design = study["id"], from_dict(STUDY)
    assert [c["name"] for c in study["conditions"]] == ["sparc", "wizard", "random"]
    people = {}
    for name in ("alice", "bob", "carol"):
        token = add_user(settings, name, "trainee")
        e = client.post(f"/api/studies/{sid}/participants", json={"username": name}, headers=researcher)
        assert e.status_code == 201, e.text
        people[e.json()["code"]] = (bearer(token), e.json()["order"])
    assert list(people) == ["P01", "P02", "P03"]
    for k, (_who, order) in enumerate(people.values()):
        assert tuple(order) == design.order_of(k)  # the balanced Latin square's row k
    for code, (who, order) in people.items():
        for position, condition in enumerate(order, start=1):
            r = client.post(f"/api/studies/{sid}/participants/{code}/next", headers=who)
            assert r.status_code == 201, r.text
            session = r.json()
            assert (session["study_id"], session["participant"]) == (sid, code)
            assert (session["study_condition"], session["position"]) == (None, position)  # the blind
            board = client.get(f"/api/studies/{sid}/participants", headers=researcher).json()
            (mine,) = (row for row in board if row["participant"] == code)
            assert (mine["condition"], mine["session_id"]) == (condition, session["id"])
            assert session["coach"] is False  # coach mode is off in a study, even for a trainee
            again = client.post(f"/api/studies/{sid}/participants/{code}/next", headers=who)
            assert again.status_code == 200 and again.json()["id"] == session["id"]
            early = client.post(f"/api/sessions/{session['id']}/questionnaire", json=TLX, headers=who)
            assert early.status_code == 409 and "not ended" in early.text
            steps = run_session(client, who, session)
            assert steps[-1]["next_proposal"] is None
            assert client.get(f"/api/sessions/{session['id']}", headers=who).json()["status"] == "ended"
            if condition == "wizard":
                assert all(s["decision"] == "chosen" and s["intervened"] for s in steps)
            owed = client.post(f"/api/studies/{sid}/participants/{code}/next", headers=who)
            assert owed.status_code == 409 and "questionnaire" in owed.text
            q = client.post(f"/api/sessions/{session['id']}/questionnaire", json=TLX, headers=who)
            assert q.status_code == 201, q.text
            assert q.json()["tlx"] == pytest.approx(sum(TLX.values()) / 6)
            twice = client.post(f"/api/sessions/{session['id']}/questionnaire", json=TLX, headers=who)
            assert twice.status_code == 409
        done = client.post(f"/api/studies/{sid}/participants/{code}/next", headers=who)
        assert done.status_code == 410 and "finished" in done.text

    res = client.get(f"/api/studies/{sid}/results", headers=researcher)
    assert res.status_code == 200, res.text
    body = res.json()
    assert len(body["rows"]) == 9
    row = body["rows"][0]
    assert {"participant", "condition", "position", "steps", "interventions"} <= set(row)
    assert {"intervention_ratio", "tlx_mental", "tlx_frustration"} <= set(row)
    assert {"agreement", "final_performance", "tlx", "median_response_ms", "time_to_finish_s"} <= set(row)
    wizard = [r for r in body["rows"] if r["condition"] == "wizard"]
    assert all(r["intervention_ratio"] == 1.0 and r["steps"] == 4 for r in wizard)
    assert body["summary"]["wizard"]["intervention_ratio"]["mean"] == 1.0
    assert {(c["a"], c["b"]) for c in body["comparisons"]} == {
        ("sparc", "wizard"),
        ("sparc", "random"),
        ("wizard", "random"),
    }
    for row in body["rows"]:
        assert tuple(row["order"]) == tuple(people[row["participant"]][1])
        assert row["condition"] == row["order"][row["position"] - 1]


def test_the_results_export_opens_in_pandas_with_the_codebooks_types(
    client: TestClient, settings: Settings, researcher
) -> None:
    sid = client.post("/api/studies", json=STUDY, headers=researcher).json()["id"]
    token = add_user(settings, "dora", "trainee")
    who = bearer(token)
    client.post(f"/api/studies/{sid}/participants", json={"username": "dora"}, headers=researcher)
    session = client.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
    run_session(client, who, session)
    client.post(f"/api/sessions/{session['id']}/questionnaire", json=TLX, headers=who)
    codebook = client.get(f"/api/studies/{sid}/datapackage.json?format=csv", headers=researcher).json()
    fields = {f["name"]: f["type"] for f in codebook["resources"][0]["schema"]["fields"]}
    csv = client.get(f"/api/studies/{sid}/results?format=csv", headers=researcher)
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    parquet = client.get(f"/api/studies/{sid}/results?format=parquet", headers=researcher)
    # CSV carries no types: it is read with the codebook's; Parquet carries them (the same).
    dtypes = {"string": "string", "integer": "Int64", "number": "float64"}
    from_csv = pd.read_csv(io.BytesIO(csv.content), dtype={n: dtypes[t] for n, t in fields.items()})
    frames = [from_csv, pd.read_parquet(io.BytesIO(parquet.content))]
    kinds = {"string": "OT", "integer": "i", "number": "f"}
    for frame in frames:
        assert list(frame.columns) == list(fields)
        assert len(frame) == 1 and frame["participant"].iloc[0] == "P01"
        for name, kind in fields.items():
            assert frame[name].dtype.kind in kinds[kind] or pd.api.types.is_string_dtype(frame[name]), name
            if kind == "string":
                assert pd.api.types.is_string_dtype(frame[name]) or frame[name].dtype == object, name
        assert frame["tlx_mental"].iloc[0] == 40.0


def test_refusals_say_what_is_wrong_and_change_nothing(
    client: TestClient, settings: Settings, researcher
) -> None:
    assert client.post("/api/studies", json=STUDY).status_code == 403  # a trainee
    bad = {**STUDY, "conditions": [{**STUDY["conditions"][0], "learner": "oracle"}]}
    r = client.post("/api/studies", json=bad, headers=researcher)
    # The schema's own refusal: where (the condition's learner), what was given and what may be.
    assert r.status_code == 422
    (problem,) = r.json()["detail"]
    assert problem["loc"] == ["body", "conditions", 0, "learner"] and problem["input"] == "oracle"
    assert "'sparc'" in problem["msg"] and "'wizard'" in problem["msg"]
    r = client.post("/api/studies", json={**STUDY, "conditions": []}, headers=researcher)
    assert r.status_code == 422
    # What the schema cannot say is said by the study's own check, in words.
    twice = {**STUDY, "conditions": [STUDY["conditions"][0]] * 2}
    r = client.post("/api/studies", json=twice, headers=researcher)
    assert r.status_code == 422 and "names must differ" in r.text
    sid = client.post("/api/studies", json={**STUDY, "participants": 1}, headers=researcher).json()["id"]
    assert client.post("/api/studies/nope/participants", json={}, headers=researcher).status_code == 404
    r = client.post(f"/api/studies/{sid}/participants", json={"username": "ghost"}, headers=researcher)
    assert r.status_code == 422 and "no user named 'ghost'" in r.text
    link = client.post(f"/api/studies/{sid}/participants", json={}, headers=researcher)
    assert link.status_code == 201 and "/study/join?token=" in link.json()["link"]
    full = client.post(f"/api/studies/{sid}/participants", json={}, headers=researcher)
    assert full.status_code == 409 and "full" in full.text
    other = client.post(f"/api/studies/{sid}/participants/P01/next")  # tester is not P01
    assert other.status_code == 404
    assert client.post(f"/api/studies/{sid}/participants/P09/next", headers=researcher).status_code == 404
    plain = client.post("/api/sessions", json={}).json()["id"]
    r = client.post(f"/api/sessions/{plain}/questionnaire", json=TLX)
    assert r.status_code == 404 and "no questionnaire" in r.text
    for bad in (101, 38.5, 40.0, "38", True):
        r = client.post(f"/api/sessions/{plain}/questionnaire", json={**TLX, "effort": bad})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "effort"]
    assert client.get(f"/api/studies/{sid}/results?format=xlsx", headers=researcher).status_code == 422
    assert client.get(f"/api/studies/{sid}/results", headers=researcher).json()["rows"] == []


def test_the_practice_comes_first_and_asks_no_questionnaire(
    client: TestClient, settings: Settings, researcher: dict[str, str]
) -> None:
    sid = client.post("/api/studies", json={**STUDY, "practice_steps": 2}, headers=researcher).json()["id"]
    who = bearer(add_user(settings, "erin", "trainee"))
    client.post(f"/api/studies/{sid}/participants", json={"username": "erin"}, headers=researcher)
    practice = client.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
    assert (practice["position"], practice["study_condition"], practice["steps_total"]) == (0, None, 2)
    learner = client.get(f"/api/sessions/{practice['id']}", headers=researcher).json()["learner"]
    assert practice["learner"] is None and learner == "sparc"  # P01's first condition's settings
    run_session(client, who, practice)
    r = client.post(f"/api/sessions/{practice['id']}/questionnaire", json=TLX, headers=who)
    assert r.status_code == 404 and "the practice has no questionnaire" in r.text
    where = client.get(f"/api/studies/{sid}/participants/P01", headers=who).json()
    assert (where["stage"], where["position"], where["condition"]) == ("start", 1, None)  # the blind
    told = client.get(f"/api/studies/{sid}/participants/P01", headers=researcher).json()
    assert (told["stage"], told["position"], told["condition"]) == ("start", 1, "sparc")
    first = client.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
    assert (first["position"], first["study_condition"]) == (1, None)
    assert client.get(f"/api/studies/{sid}/results", headers=researcher).json()["rows"] == []  # nothing ended


def test_results_count_only_what_the_participant_decided_or_watched(
    client: TestClient, settings: Settings, researcher: dict[str, str]
) -> None:
    """A step whose countdown ran out while no page of the session was open is nobody's decision:
    the results leave it out (the scorecard's rule, ``app/sessions/attended.py``)."""
    from sqlalchemy import text

    from app.store import open_database

    sid = client.post("/api/studies", json=STUDY, headers=researcher).json()["id"]
    who = bearer(add_user(settings, "ann", "trainee"))
    client.post(f"/api/studies/{sid}/participants", json={"username": "ann"}, headers=researcher)
    sessions = []
    for _ in STUDY["conditions"]:
        session = client.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
        run_session(client, who, session)
        client.post(f"/api/sessions/{session['id']}/questionnaire", json=TLX, headers=who)
        sessions.append(session["id"])
    before = {
        r["session_id"]: r["steps"]
        for r in client.get(f"/api/studies/{sid}/results", headers=researcher).json()["rows"]
    }
    assert set(before.values()) == {4}
    # As if the first step of the first session had run out with nobody watching.
    db = open_database(settings.database_url)
    with db.engine.begin() as conn:
        conn.execute(
            text("UPDATE steps SET input = 'timer', watched = :no WHERE session_id = :s AND step = 0"),
            {"no": False, "s": sessions[0]},
        )
    db.dispose()
    after = {
        r["session_id"]: r["steps"]
        for r in client.get(f"/api/studies/{sid}/results", headers=researcher).json()["rows"]
    }
    assert after == {**before, sessions[0]: 3}
