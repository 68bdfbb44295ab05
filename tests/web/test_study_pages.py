"""The studies' pages: the one-time link, the participant's page, the researcher's results and figure."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from urllib.parse import unquote, urlparse

from app.config import Settings
from tests.web.conftest import TestClient, add_user, bearer
from tests.web.test_api_studies import STUDY, TLX, run_session


def test_the_results_page_shows_the_tables_the_figure_and_the_exports(
    client: TestClient, settings: Settings
) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    sid = client.post("/api/studies", json=STUDY, headers=researcher).json()["id"]
    for name in ("ann", "ben"):
        who = bearer(add_user(settings, name, "trainee"))
        code = client.post(
            f"/api/studies/{sid}/participants", json={"username": name}, headers=researcher
        ).json()["code"]
        for _ in STUDY["conditions"]:
            session = client.post(f"/api/studies/{sid}/participants/{code}/next", headers=who).json()
            run_session(client, who, session)
            after = client.get(f"/sessions/{session['id']}/next", headers=who, follow_redirects=False)
            assert after.status_code == 303 and after.headers["location"] == f"/studies/{sid}/participate"
            client.post(f"/api/sessions/{session['id']}/questionnaire", json=TLX, headers=who)
    page = client.get(f"/studies/{sid}/results", headers=researcher)
    assert page.status_code == 200
    for text in ("Per condition (mean ± sd)", "Paired comparisons", "wizard", "P02", "2 participants"):
        assert text in page.text
    # Measures in words, times in seconds, numbers without exponents.
    assert "intervention ratio (interventions / steps)</th>" in page.text
    assert "intervention_ratio" not in page.text
    assert "median response time (s)" in page.text and "(ms)" not in page.text
    assert "e+0" not in page.text and "mental 40 · physical 5" in page.text
    assert f"/api/studies/{sid}/results?format=parquet" in page.text
    png = client.get(f"/studies/{sid}/figure.png", headers=researcher)
    assert png.status_code == 200 and png.content.startswith(b"\x89PNG")
    assert client.get(f"/studies/{sid}/results").status_code == 403  # a trainee


def test_a_one_time_link_signs_the_participant_in_once(client: TestClient, settings: Settings) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    sid = client.post("/api/studies", json=STUDY, headers=researcher).json()["id"]
    link = client.post(f"/api/studies/{sid}/participants", json={}, headers=researcher).json()["link"]
    path = urlparse(link).path + "?" + urlparse(link).query
    with TestClient(client.app) as browser:
        first = browser.get(path, follow_redirects=False)
        assert first.status_code == 303 and first.headers["location"] == f"/studies/{sid}/participate"
        page = browser.get(f"/studies/{sid}/participate")
        assert page.status_code == 200 and "Supervise the robot." in page.text and 'id="start"' in page.text
        again = TestClient(client.app).get(path, follow_redirects=False)
        assert again.status_code == 404 and "used already" in again.text


def test_a_plain_session_continues_to_its_review(client: TestClient) -> None:
    sid = client.post("/api/sessions", json={}).json()["id"]
    client.post(f"/api/sessions/{sid}/end")
    after = client.get(f"/sessions/{sid}/next", follow_redirects=False)
    assert after.status_code == 303 and after.headers["location"] == f"/sessions/{sid}/review"


def test_the_tlx_form_refuses_scales_the_participant_did_not_set(
    client: TestClient, settings: Settings
) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    who = bearer(add_user(settings, "ann", "trainee"))
    sid = client.post("/api/studies", json=STUDY, headers=researcher).json()["id"]
    client.post(f"/api/studies/{sid}/participants", json={"username": "ann"}, headers=researcher)
    session = client.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
    run_session(client, who, session)
    url = f"/studies/{sid}/participate/questionnaire"
    form = {"session_id": session["id"], **{k: "50" for k in TLX}}  # six untouched sliders
    r = client.post(url, data=form, headers=who, follow_redirects=False)
    problem = unquote(r.headers["location"])
    assert r.status_code == 303 and "Mental demand, Physical demand" in problem and "are not set" in problem
    # The page's own clock (ms since it loaded): mental set at 1 s, physical at 2 s, …, sent at 10 s.
    times = {"sent": "10000", **{f"set_{k}": str(1000 * (i + 1)) for i, k in enumerate(TLX)}}
    partly = {**form, **times, "set_effort": ""}
    r = client.post(url, data=partly, headers=who, follow_redirects=False)
    assert "Set every scale yourself: Effort is not set yet" in unquote(r.headers["location"])
    assert client.get(f"/api/studies/{sid}/participants/P01", headers=who).json()["stage"] == "questionnaire"
    for effort in ("yesterday", "2026-12-25T03:00:00+00:00", "-5", "10001", "nan", "inf"):
        # not a time on the page's clock, or one after the form was sent: not set
        r = client.post(
            url, data={**form, **times, "set_effort": effort}, headers=who, follow_redirects=False
        )
        assert "Effort is not set yet" in unquote(r.headers["location"]), effort
    without_sent = {**form, **times, "sent": ""}
    r = client.post(url, data=without_sent, headers=who, follow_redirects=False)
    assert "Mental demand, Physical demand, Temporal demand" in unquote(r.headers["location"])
    assert client.get(f"/api/studies/{sid}/participants/P01", headers=who).json()["stage"] == "questionnaire"
    before = datetime.now(UTC)
    r = client.post(url, data={**form, **times}, headers=who, follow_redirects=False)
    after = datetime.now(UTC)
    assert r.headers["location"] == f"/studies/{sid}/participate"
    (row,) = client.get(f"/api/studies/{sid}/results", headers=researcher).json()["rows"]
    assert row["tlx_mental"] == 50 and set(row["tlx_set_at"]) == set(TLX)
    # On the server's clock: each scale so long before the server received the answer.
    for i, k in enumerate(TLX):
        when = datetime.fromisoformat(row["tlx_set_at"][k])
        ago = timedelta(milliseconds=10000 - 1000 * (i + 1))
        assert before - ago <= when <= after - ago, (k, when)


def test_a_study_session_cannot_be_ended_early_from_its_page(client: TestClient, settings: Settings) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    who = bearer(add_user(settings, "ben", "trainee"))
    sid = client.post("/api/studies", json={**STUDY, "practice_steps": 5}, headers=researcher).json()["id"]
    client.post(f"/api/studies/{sid}/participants", json={"username": "ben"}, headers=researcher)
    practice = client.post(f"/api/studies/{sid}/participants/P01/next", headers=who).json()
    r = client.post(f"/sessions/{practice['id']}/control", data={"verb": "end"}, headers=who)
    assert r.status_code == 409 and "the practice cannot be ended early" in r.text and "5 steps" in r.text
    assert client.get(f"/api/sessions/{practice['id']}", headers=who).json()["status"] == "running"
    paused = client.post(f"/sessions/{practice['id']}/control", data={"verb": "pause"}, headers=who)
    assert paused.status_code in (200, 303)  # a break is fine
    plain = client.post("/api/sessions", json={}, headers=researcher).json()["id"]
    ended = client.post(f"/sessions/{plain}/control", data={"verb": "end"}, headers=researcher)
    assert ended.status_code in (200, 303)  # any other session ends when asked
