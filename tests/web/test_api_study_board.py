"""A researcher's scripts: the studies and the board, a lost link re-issued, a participant withdrawn."""

from __future__ import annotations

from urllib.parse import urlparse

from app.config import Settings
from tests.web.conftest import TestClient, add_user, bearer
from tests.web.test_api_studies import STUDY, TLX, run_session


def path_of(link: str) -> str:
    return urlparse(link).path + "?" + urlparse(link).query


def test_the_list_and_the_board_say_who_is_where(client: TestClient, settings: Settings) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    assert client.get("/api/studies", headers=researcher).json() == []
    sid = client.post("/api/studies", json=STUDY, headers=researcher).json()["id"]
    (listed,) = client.get("/api/studies", headers=researcher).json()
    assert (listed["id"], listed["enrolled"], listed["participants"]) == (sid, 0, 4)
    assert listed["conditions"] == ["sparc", "wizard", "random"] and listed["created_by"] == "res"
    who = bearer(add_user(settings, "ann", "trainee"))
    client.post(f"/api/studies/{sid}/participants", json={"username": "ann"}, headers=researcher)
    client.post(f"/api/studies/{sid}/participants", json={}, headers=researcher)
    session = client.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
    run_session(client, who, session)
    board = client.get(f"/api/studies/{sid}/participants", headers=researcher).json()
    assert [(p["participant"], p["stage"], p["position"]) for p in board] == [
        ("P01", "questionnaire", 1),
        ("P02", "start", 1),
    ]
    assert [p["by_link"] for p in board] == [False, True] and board[0]["session_id"] == session["id"]
    assert board[0]["last_seen"] > board[1]["last_seen"]  # P01 has decided since P02 was enrolled
    assert client.get("/api/studies", headers=who).status_code == 403  # a participant
    assert client.get(f"/api/studies/{sid}/participants", headers=who).status_code == 403
    assert client.get("/api/studies/nope/participants", headers=researcher).status_code == 404


def test_a_lost_link_is_re_issued_and_the_old_one_stops_working(
    client: TestClient, settings: Settings
) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    sid = client.post("/api/studies", json=STUDY, headers=researcher).json()["id"]
    old = client.post(f"/api/studies/{sid}/participants", json={}, headers=researcher).json()["link"]
    # Each browser is its own client of the one app (its cookies its own; the lifespan is ``client``'s).
    phone = TestClient(client.app)
    assert phone.get(path_of(old), follow_redirects=False).status_code == 303
    csrf = phone.get(f"/studies/{sid}/participate").text.split('name="csrf_token" value="')[1].split('"')[0]
    started = phone.post(
        f"/studies/{sid}/participate/next", data={"csrf_token": csrf}, follow_redirects=False
    )
    session_id = started.headers["location"].rsplit("/", 1)[1]
    # The participant closed the browser: the researcher hands over a new link.
    r = client.post(f"/api/studies/{sid}/participants/P01/link", headers=researcher)
    assert r.status_code == 201 and r.json()["participant"] == "P01"
    new = r.json()["link"]
    assert new != old and "/study/join?token=" in new
    again = TestClient(client.app)
    assert again.get(path_of(old), follow_redirects=False).status_code == 404
    back = again.get(path_of(new))
    assert back.status_code == 200 and back.url.path == f"/sessions/{session_id}"  # where they were
    replaced = client.post(f"/api/studies/{sid}/participants/P01/link", headers=researcher).json()["link"]
    third = TestClient(client.app)
    assert third.get(path_of(new), follow_redirects=False).status_code == 404  # spent
    assert third.get(path_of(replaced), follow_redirects=False).status_code == 303
    add_user(settings, "bob", "trainee")
    client.post(f"/api/studies/{sid}/participants", json={"username": "bob"}, headers=researcher)
    own = client.post(f"/api/studies/{sid}/participants/P02/link", headers=researcher)
    assert own.status_code == 422 and "their own account" in own.text
    assert client.post(f"/api/studies/{sid}/participants/P09/link", headers=researcher).status_code == 404
    assert client.post(f"/api/studies/{sid}/participants/P01/link").status_code == 403  # a trainee


def test_a_withdrawn_participant_is_kept_marked_and_left_out_of_the_results(
    client: TestClient, settings: Settings
) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    sid = client.post("/api/studies", json=STUDY, headers=researcher).json()["id"]
    people = {}
    for name in ("ann", "ben"):
        people[name] = bearer(add_user(settings, name, "trainee"))
        client.post(f"/api/studies/{sid}/participants", json={"username": name}, headers=researcher)
    for code, who in zip(("P01", "P02"), people.values(), strict=True):
        session = client.post(f"/api/studies/{sid}/participants/{code}/next", headers=who).json()
        run_session(client, who, session)
        client.post(f"/api/sessions/{session['id']}/questionnaire", json=TLX, headers=who)
    running = client.post(f"/api/studies/{sid}/participants/P02/next", headers=people["ben"]).json()
    rows = client.get(f"/api/studies/{sid}/results", headers=researcher).json()["rows"]
    assert {r["participant"] for r in rows} == {"P01", "P02"}
    assert all(r["session_id"] for r in rows)  # each row joins its session's steps
    r = client.post(f"/api/studies/{sid}/participants/P02/withdraw", headers=researcher)
    assert r.status_code == 200 and r.json()["stage"] == "withdrawn" and r.json()["withdrawn_at"]
    assert client.get(f"/api/sessions/{running['id']}", headers=researcher).json()["status"] == "ended"
    rows = client.get(f"/api/studies/{sid}/results", headers=researcher).json()["rows"]
    assert {r["participant"] for r in rows} == {"P01"}
    steps = client.get(f"/api/sessions/{running['id']}/steps", headers=researcher)
    assert steps.status_code == 200  # their data is kept
    again = client.post(f"/api/studies/{sid}/participants/P02/withdraw", headers=researcher)
    assert again.status_code == 409 and "withdrawn already" in again.text
    gone = client.post(f"/api/studies/{sid}/participants/P02/next", headers=people["ben"])
    assert gone.status_code == 409 and "withdrawn" in gone.text
    page = client.get(f"/studies/{sid}/participate", headers=people["ben"])
    assert "You have left the study" in page.text
