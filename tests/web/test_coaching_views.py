"""Coaching on the pages and the API: coach mode per session (on for a trainee by default), the
scorecard, the map, the replay and progress."""

from __future__ import annotations

import html
import re
from typing import Any

from app.domain import ACTION_NAMES, Action
from app.supervisor import paper_rule
from tests.web.conftest import TestClient, add_user, bearer

SIMULATION = "a real child has no such rule"


def text_of(page: str) -> str:
    """A page's text without its tags."""
    return html.unescape(re.sub(r"<[^>]+>", "", page))


def session(client: TestClient, **body: Any) -> str:
    body = {"learner": "random", "seed": 1, "countdown_s": None, **body}
    return str(client.post("/api/sessions", json=body).json()["id"])


def decide(client: TestClient, sid: str, *, wrong: bool) -> Action:
    """Decide the pending proposal with the expert's action or a wrong one; returns the expert's."""
    p = client.get(f"/api/sessions/{sid}/proposal").json()
    expert = paper_rule(p["state"], 0.6, 0.6)
    action = Action((int(expert) + 1) % 3) if wrong else expert
    r = client.post(
        f"/api/sessions/{sid}/decisions", json={"proposal_id": p["proposal_id"], "action": action.label}
    )
    assert r.status_code == 200, r.text
    return expert


def test_coach_mode_is_on_for_a_trainee_by_default_and_can_be_set(client: TestClient) -> None:
    assert client.get(f"/api/sessions/{session(client)}").json()["coach"] is True
    assert client.get(f"/api/sessions/{session(client, coach=False)}").json()["coach"] is False


def test_coach_mode_is_off_by_default_for_a_researcher(client: TestClient, settings: Any) -> None:
    token = add_user(settings, "rita", "researcher")
    r = client.post("/api/sessions", json={"learner": "random"}, headers=bearer(token))
    assert r.status_code == 201 and r.json()["coach"] is False


def test_a_coach_that_is_not_a_boolean_is_refused_and_nothing_is_made(client: TestClient) -> None:
    r = client.post("/api/sessions", json={"learner": "random", "coach": "sometimes"})
    assert r.status_code == 422 and "coach" in r.text
    assert client.get("/api/sessions").json() == []


def test_after_a_wrong_decision_the_live_page_says_what_the_expert_would_have_done(
    client: TestClient,
) -> None:
    sid = session(client)
    expert = decide(client, sid, wrong=True)
    page = text_of(client.get(f"/sessions/{sid}").text)
    verb = {"encouragement": "encouraged", "waving": "waved", "proposition": "proposed"}[expert.label]
    assert f"Coach, not the expert's choice: The expert would have {verb}:" in page
    # Not the box of a right choice: a wrong one that did not lower performance looks different too.
    assert 'class="coach wrong"' in client.get(f"/sessions/{sid}").text
    assert SIMULATION in page
    decide(client, sid, wrong=False)
    page = text_of(client.get(f"/sessions/{sid}").text)
    assert "Coach: Right: the expert would have" in page
    assert 'class="coach wrong"' not in client.get(f"/sessions/{sid}").text


def test_with_coach_mode_off_the_live_page_shows_nothing_of_the_expert(client: TestClient) -> None:
    sid = session(client, coach=False)
    decide(client, sid, wrong=True)
    page = client.get(f"/sessions/{sid}").text
    assert "expert" not in page.lower() and SIMULATION not in page


def test_the_form_has_coach_mode_ticked_for_a_trainee_and_unticking_turns_it_off(client: TestClient) -> None:
    home = client.get("/").text
    assert 'name="coach" value="1" aria-describedby="coach-hint" checked' in home
    form = {"learner": "random", "coach_shown": "1"}
    r = client.post("/sessions", data=form, follow_redirects=False)
    sid = r.headers["location"].rsplit("/", 1)[1]
    assert client.get(f"/api/sessions/{sid}").json()["coach"] is False
    r = client.post("/sessions", data={**form, "coach": "1"}, follow_redirects=False)
    sid = r.headers["location"].rsplit("/", 1)[1]
    assert client.get(f"/api/sessions/{sid}").json()["coach"] is True


def test_action_names_cover_the_expert_words() -> None:
    assert set(ACTION_NAMES) == {"encouragement", "waving", "proposition"}


# -- the review: scorecard, map, replay -------------------------------------------------------------


def played(client: TestClient, steps: int, *, wrong_every: int = 3, end: bool = True, **body: Any) -> str:
    """A session of ``steps`` decisions, every ``wrong_every``-th one wrong; ended by default."""
    sid = session(client, **body)
    for i in range(steps):
        decide(client, sid, wrong=i % wrong_every == 0)
    if end:
        assert client.post(f"/api/sessions/{sid}/end").status_code == 200
    return sid


def test_the_scorecard_counts_the_wrong_decisions_by_their_steps(client: TestClient) -> None:
    sid = played(client, 12)
    r = client.get(f"/api/sessions/{sid}/scorecard")
    assert r.status_code == 200, r.text
    card = r.json()
    assert card["session_id"] == sid and card["steps"] == 12
    wrong = sorted(s for steps in card["errors"].values() for s in steps)
    assert wrong == [0, 3, 6, 9]  # every third decision chose an action the expert would not have
    assert (
        card["agreement"] == 8 / 12 and card["agreement_early"] == 8 / 12 and card["agreement_late"] is None
    )
    assert set(card["errors"]) == {"accepted_wrong", "overrode_right", "chose_wrong"}
    assert card["overridden"]["count"] + card["accepted"]["count"] == 12
    assert 0.0 <= card["robot_agreement"] <= 1.0 and card["expert_final_performance"] is not None
    assert SIMULATION in card["note"]


def test_the_scorecard_is_kept_once_the_session_has_ended(client: TestClient) -> None:
    sid = played(client, 4)
    first = client.get(f"/api/sessions/{sid}/scorecard").json()
    reviews = client.app.state.reviews  # type: ignore[attr-defined]
    assert sid in reviews._reviews
    assert client.get(f"/api/sessions/{sid}/scorecard").json() == first


def test_a_running_session_is_scored_afresh(client: TestClient) -> None:
    sid = played(client, 3, end=False)
    assert client.get(f"/api/sessions/{sid}/scorecard").json()["steps"] == 3
    decide(client, sid, wrong=False)
    assert client.get(f"/api/sessions/{sid}/scorecard").json()["steps"] == 4


def test_another_trainees_scorecard_map_and_replay_are_not_found(client: TestClient, settings: Any) -> None:
    sid = played(client, 2)
    other = bearer(add_user(settings, "olga", "trainee"))
    for url in ("/api/sessions/{}/scorecard", "/sessions/{}/map.png", "/sessions/{}/replay?step=0"):
        assert client.get(url.format(sid), headers=other).status_code == 404
    researcher = bearer(add_user(settings, "rita", "researcher"))
    assert client.get(f"/api/sessions/{sid}/scorecard", headers=researcher).status_code == 200


def test_an_unknown_session_has_no_scorecard(client: TestClient) -> None:
    r = client.get("/api/sessions/nosuchsession/scorecard")
    assert r.status_code == 404 and "nosuchsession" in r.text


def test_the_review_page_loads_the_scorecard_and_the_map(client: TestClient) -> None:
    sid = played(client, 6)
    page = client.get(f"/sessions/{sid}").text
    assert f'hx-get="/sessions/{sid}/scorecard"' in page and 'id="replay-slider"' in page
    part = client.get(f"/sessions/{sid}/scorecard").text
    assert f'src="/sessions/{sid}/map.png"' in part
    alt = html.unescape(re.search(r'alt="([^"]+)"', part).group(1))  # type: ignore[union-attr]
    assert "threshold lines" in alt and "motivation threshold 0.6" in alt
    assert f'href="/sessions/{sid}/review?step=0#replay"' in part and "review?step=3#replay" in part
    png = client.get(f"/sessions/{sid}/map.png")
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_replay_shows_a_step_as_it_was_and_where_the_next_mistake_is(client: TestClient) -> None:
    sid = played(client, 8)
    step = client.get(f"/sessions/{sid}/replay?step=1").text
    assert 'data-step="1"' in step and 'data-next-mistake="3"' in step and 'data-previous-mistake="0"' in step
    words = text_of(step)
    assert "The robot's proposal" in words and "% sure" in words and "Response time:" in words
    assert "Coach: Right: the expert would have" in words
    assert "after learning from this step the robot proposed" in words
    wrong = text_of(client.get(f"/sessions/{sid}/replay?step=3").text)
    assert "Coach, not the expert's choice: The expert would have" in wrong
    last = client.get(f"/sessions/{sid}/replay?step=999").text
    assert 'data-step="7"' in last and "the session ended after this step" in last
    assert client.get(f"/sessions/{sid}/replay?step=-1").status_code == 422


def test_the_review_page_opens_the_step_in_its_address(client: TestClient) -> None:
    sid = played(client, 5)
    page = client.get(f"/sessions/{sid}/review?step=3").text
    assert 'value="3"' in page and f'hx-get="/sessions/{sid}/replay?step=3"' in page
    page = client.get(f"/sessions/{sid}/review?step=40").text
    assert f'hx-get="/sessions/{sid}/replay?step=4"' in page
    page = client.get(f"/sessions/{sid}/review?step=abc").text
    assert f'hx-get="/sessions/{sid}/replay?step=0"' in page


# -- progress across sessions ------------------------------------------------------------------------


def test_progress_lists_ones_own_sessions_oldest_first(client: TestClient) -> None:
    first = played(client, 6, wrong_every=2)  # 3 of 6 wrong
    second = played(client, 6, wrong_every=6)  # 1 of 6 wrong
    session(client)  # no steps yet: not listed
    body = client.get("/api/progress").json()
    assert body["user"] == "tester" and SIMULATION in body["note"]
    rows = body["sessions"]
    assert [r["session_id"] for r in rows] == [first, second]
    assert [r["agreement"] for r in rows] == [0.5, 5 / 6]
    assert [r["steps"] for r in rows] == [6, 6]
    assert all(0 <= r["interventions_per_100"] <= 100 for r in rows)
    assert all(r["median_response_ms"] is None or r["median_response_ms"] >= 0 for r in rows)


def test_a_trainee_may_not_see_anothers_progress(client: TestClient, settings: Any) -> None:
    add_user(settings, "olga", "trainee")
    r = client.get("/api/progress?user=olga")
    assert r.status_code == 403 and "own progress only" in r.text
    assert client.get("/progress?user=olga").status_code == 403


def test_a_researcher_picks_any_trainee(client: TestClient, settings: Any) -> None:
    sid = played(client, 4)
    researcher = bearer(add_user(settings, "rita", "researcher"))
    body = client.get("/api/progress?user=tester", headers=researcher).json()
    assert [r["session_id"] for r in body["sessions"]] == [sid]
    assert client.get("/api/progress", headers=researcher).json() == {
        "user": "rita",
        "sessions": [],
        "note": body["note"],
    }
    r = client.get("/api/progress?user=nobody", headers=researcher)
    assert r.status_code == 404 and "no user named 'nobody'" in r.text
    page = client.get("/progress?user=tester", headers=researcher).text
    assert '<option value="tester" selected>' in page and "Progress of tester" in page


def test_the_progress_page_draws_the_figures_and_tabulates_them(client: TestClient) -> None:
    played(client, 6, wrong_every=2)
    played(client, 6, wrong_every=6)
    page = client.get("/progress").text
    assert page.count('<svg class="progress-chart"') == 2 and page.count("<polyline") == 3
    words = text_of(page)
    assert "50.0 %" in words and "83.3 %" in words and "session 2: 83 %" in words
    assert SIMULATION in words
    assert "has no sessions with steps yet" in text_of(
        client.get("/progress", headers=bearer(add_user(client.app.state.settings, "nina"))).text  # type: ignore[attr-defined]
    )


def test_a_session_without_steps_has_an_empty_scorecard_that_says_so(client: TestClient) -> None:
    sid = played(client, 0)
    card = client.get(f"/api/sessions/{sid}/scorecard").json()
    assert card["steps"] == 0 and card["final_performance"] is None
    assert all(steps == [] for steps in card["errors"].values())
    part = client.get(f"/sessions/{sid}/scorecard").text
    assert "nothing to score yet" in part and "map.png" not in part
    assert "no steps to replay" in client.get(f"/sessions/{sid}/replay").text
