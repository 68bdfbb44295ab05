"""The study's blind: a participant reaches none of the expert's pages while they take part; a
study session stays closed to them after it unless the study debriefs; a practice or a session
cannot be ended early."""

from __future__ import annotations

import json
import queue
import threading
from typing import Any

import httpx

from app.config import Settings
from app.server import ServerThread
from tests.web.conftest import TestClient, add_user, bearer
from tests.web.test_api_studies import STUDY, TLX, run_session

#: Every page and API route that shows the expert, a score against it, the hidden learner's
#: proposals or starts a session of one's own: (method, path); ``{s}`` is a session's id.
EXPERT_URLS = (
    ("GET", "/partials/sessions"),
    ("POST", "/sessions"),
    ("GET", "/progress"),
    ("GET", "/api/progress"),
    ("POST", "/api/sessions"),
    ("GET", "/sessions/{s}/review"),
    ("GET", "/sessions/{s}/replay"),
    ("GET", "/sessions/{s}/scorecard"),
    ("GET", "/sessions/{s}/map.png"),
    ("GET", "/sessions/{s}/export"),
    ("GET", "/api/sessions/{s}/scorecard"),
    ("GET", "/api/sessions/{s}/steps"),
)


def closed(client: TestClient, who: dict[str, str], session_id: str) -> dict[str, int]:
    """The status of every expert URL for ``who`` (with ``{s}`` the session)."""
    got = {}
    for method, path in EXPERT_URLS:
        url = path.format(s=session_id)
        body: dict[str, Any] | None = {} if url == "/api/sessions" else None
        r = client.request(method, url, headers=who, json=body, follow_redirects=False)
        got[f"{method} {url}"] = r.status_code
    return got


def test_a_participant_reaches_no_expert_page_while_taking_part(
    client: TestClient, settings: Settings
) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    who = bearer(add_user(settings, "ann", "trainee"))
    own = client.post("/api/sessions", json={}, headers=who).json()["id"]
    before = closed(client, who, own)
    assert all(code in (200, 201, 303) for code in before.values()), before  # a trainee sees them all
    study = {**STUDY, "practice_steps": 2}
    sid = client.post("/api/studies", json=study, headers=researcher).json()["id"]
    client.post(f"/api/studies/{sid}/participants", json={"username": "ann"}, headers=researcher)
    home = client.get("/", headers=who, follow_redirects=False)
    assert home.status_code == 303 and home.headers["location"] == f"/studies/{sid}/participate"
    practice = client.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
    assert practice["learner"] is None and practice["study_condition"] is None  # the blind
    learner = client.get(f"/api/sessions/{practice['id']}", headers=researcher).json()["learner"]
    assert "practice" in practice["name"] and learner not in practice["name"]
    for session_id in (own, practice["id"]):
        assert set(closed(client, who, session_id).values()) <= {403, 404}
    end = client.post(f"/api/sessions/{practice['id']}/end", headers=who)
    assert end.status_code == 409 and "cannot be ended early" in end.text and "2 steps" in end.text
    run_session(client, who, practice)
    page = client.get(f"/sessions/{practice['id']}", headers=who, follow_redirects=False)
    assert page.status_code == 303 and page.headers["location"] == f"/sessions/{practice['id']}/next"
    sessions = []
    for _ in STUDY["conditions"]:
        session = client.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
        learner = client.get(f"/api/sessions/{session['id']}", headers=researcher).json()["learner"]
        for word in (session["study_condition"], session["learner"]):
            assert word is None  # the participant's JSON names neither (the blind)
        for word in (learner, *(c["name"] for c in STUDY["conditions"])):
            assert word not in session["name"]  # the live page's title names neither
        live = client.get(f"/sessions/{session['id']}", headers=who)
        assert live.status_code == 200 and f"learner <b>{learner}</b>" not in live.text
        assert 'href="/progress"' not in live.text  # the bar offers no page that would be closed
        run_session(client, who, session)
        assert set(closed(client, who, session["id"]).values()) <= {403, 404}
        client.post(f"/api/sessions/{session['id']}/questionnaire", json=TLX, headers=who)
        sessions.append(session["id"])
    # Finished, no debrief: the rest of the studio opens again, the study's sessions stay closed.
    assert client.get("/progress", headers=who).status_code == 200
    assert 'href="/progress"' in client.get("/account/password", headers=who).text
    assert client.get(f"/sessions/{sessions[0]}/review", headers=who).status_code == 403
    assert client.get(f"/sessions/{sessions[0]}/review", headers=researcher).status_code == 200


def test_a_study_that_debriefs_opens_the_reviews_after_the_last_questionnaire(
    client: TestClient, settings: Settings
) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    who = bearer(add_user(settings, "ben", "trainee"))
    one = {**STUDY, "debrief": True, "conditions": STUDY["conditions"][:1]}
    sid = client.post("/api/studies", json=one, headers=researcher).json()["id"]
    client.post(f"/api/studies/{sid}/participants", json={"username": "ben"}, headers=researcher)
    session = client.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
    run_session(client, who, session)
    assert client.get(f"/sessions/{session['id']}/review", headers=who).status_code == 403  # owed
    client.post(f"/api/sessions/{session['id']}/questionnaire", json=TLX, headers=who)
    assert client.get(f"/sessions/{session['id']}/review", headers=who).status_code == 200
    page = client.get(f"/studies/{sid}/participate", headers=who)
    assert "sparc" in page.text  # the debrief names the condition


def test_the_wizard_of_oz_page_shows_nothing_of_the_hidden_learner(
    client: TestClient, settings: Settings
) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    who = bearer(add_user(settings, "cat", "trainee"))
    wizard = {**STUDY, "conditions": [{**STUDY["conditions"][1], "steps": 6}]}
    sid = client.post("/api/studies", json=wizard, headers=researcher).json()["id"]
    client.post(f"/api/studies/{sid}/participants", json={"username": "cat"}, headers=researcher)
    session = client.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
    for _ in range(3):
        p = client.get(f"/api/sessions/{session['id']}/proposal", headers=who).json()
        body = {"proposal_id": p["proposal_id"], "action": "proposition"}
        assert (
            client.post(f"/api/sessions/{session['id']}/decisions", json=body, headers=who).status_code == 200
        )
    page = client.get(f"/sessions/{session['id']}", headers=who).text
    assert "→" not in page.split('id="recent"')[1].split("</ol>")[0]  # no "proposed → chosen"
    # The charts draw no proposals either (the review's charts are made the same way).
    review = client.get(f"/sessions/{session['id']}/review", headers=researcher).text
    assert review.count('"proposed_counts":{"encouragement":0,"waving":0,"proposition":0}') == 3


#: What a study's participant is never told while the study keeps its blind, wherever it appears
#: in a JSON body: the learner, the conditions, the child's thresholds (the expert's answer key).
KEPT_FROM_PARTICIPANTS = ("learner", "condition", "study_condition", "child", "pretrained")
#: What a Wizard-of-Oz session's hidden learner would give away to its participant.
HIDDEN_LEARNER = ("proposed_action", "scores", "confidence", "proposed_counts")


def told(body: Any, keys: tuple[str, ...]) -> list[str]:
    """Where in a JSON body one of ``keys`` has a value (not null): their paths."""
    found = []
    if isinstance(body, dict):
        for k, v in body.items():
            if k in keys and v is not None:
                found.append(k)
            found += [f"{k}.{inner}" for inner in told(v, keys)]
    elif isinstance(body, list):
        for i, v in enumerate(body):
            found += [f"{i}.{inner}" for inner in told(v, keys)]
    return found


def follow_json(url: str, sid: str, who: dict[str, str], out: queue.Queue[dict[str, Any]]) -> None:
    """Read a session's JSON event stream into ``out`` until the session ends."""
    with (
        httpx.Client(base_url=url, timeout=30, headers=who) as http,
        http.stream("GET", f"/api/sessions/{sid}/events") as r,
    ):
        for line in r.iter_lines():
            if line.startswith("data:"):
                body = json.loads(line[5:])
                out.put(body)
                if body.get("session", {}).get("status") == "ended":
                    return


def test_a_scripted_participant_reads_nothing_that_gives_the_condition_away(
    live_server: ServerThread, settings: Settings
) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    who = bearer(add_user(settings, "dan", "trainee"))
    seen: list[tuple[str, Any]] = []  # (what, body): every JSON body the participant read
    with httpx.Client(base_url=live_server.url, timeout=30) as http:
        sid = http.post("/api/studies", json=STUDY, headers=researcher).json()["id"]
        http.post(f"/api/studies/{sid}/participants", json={"username": "dan"}, headers=researcher)
        conditions: dict[str, str] = {}  # session id → its condition, as the researcher reads it
        for _ in STUDY["conditions"]:
            progress = http.get(f"/api/studies/{sid}/participants/P01", headers=who).json()
            session = http.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
            seen += [("progress", progress), ("next", session)]
            events: queue.Queue[dict[str, Any]] = queue.Queue()
            reader = threading.Thread(
                target=follow_json, args=(live_server.url, session["id"], who, events), daemon=True
            )
            reader.start()
            for _ in range(session["steps_total"]):
                p = http.get(f"/api/sessions/{session['id']}/proposal", headers=who).json()
                body = {"proposal_id": p["proposal_id"], "action": "proposition"}
                decided = http.post(f"/api/sessions/{session['id']}/decisions", json=body, headers=who)
                assert decided.status_code == 200, decided.text
                seen += [("proposal", p), ("decision", decided.json())]
            reader.join(timeout=30)
            assert not reader.is_alive(), "the stream did not reach the session's end"
            seen += [("event", events.get()) for _ in range(events.qsize())]
            seen.append(("session", http.get(f"/api/sessions/{session['id']}", headers=who).json()))
            seen.append(("list", http.get("/api/sessions", headers=who).json()))
            http.post(f"/api/sessions/{session['id']}/questionnaire", json=TLX, headers=who)
            mine = http.get(f"/api/sessions/{session['id']}", headers=researcher).json()
            conditions[session["id"]] = mine["condition"]
            # The researcher reads it all: the learner, the condition, the child's thresholds.
            assert mine["learner"] in ("sparc", "random") and mine["child"]["motivation_threshold"]
        wizard_id = next(s for s, condition in conditions.items() if condition == "wizard")
    assert len(seen) > 40
    for what, body in seen:
        assert told(body, KEPT_FROM_PARTICIPANTS) == [], (what, body)
        text = json.dumps(body)
        assert "threshold" not in text, (what, text)
    wizard = [(what, body) for what, body in seen if wizard_id in json.dumps(body)]
    assert len(wizard) > 10
    for what, body in wizard:
        if what == "list":
            continue  # the list holds sessions, no steps or proposals
        assert told(body, HIDDEN_LEARNER) == [], (what, body)
