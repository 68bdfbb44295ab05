"""The HTML pages: home with the form, live, review, 404; escaping."""

from __future__ import annotations

from tests.web.conftest import TestClient


def test_home_shows_the_form_and_no_sessions(client: TestClient) -> None:
    r = client.get("/")
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    for field in ("name", "profile", "motivation_threshold", "learner", "seed", "countdown_s", "pretrained"):
        assert f'name="{field}"' in r.text
    assert "No sessions yet" in r.text
    assert "/static/htmx.min.js" in r.text


def test_create_from_the_form_redirects_to_the_live_page(client: TestClient) -> None:
    form = {
        "name": "Trainee <b>1</b>",
        "profile": "asymmetric",
        "learner": "random",
        "seed": "4",
        "countdown_s": "5",
    }
    r = client.post("/sessions", data=form, follow_redirects=False)
    assert r.status_code == 303
    url = r.headers["location"]
    sid = url.rsplit("/", 1)[1]
    s = client.get(f"/api/sessions/{sid}").json()
    assert (s["child"]["profile"], s["seed"], s["countdown_s"], s["supervisor_kind"]) == (
        "asymmetric",
        4,
        5.0,
        "person",
    )
    page = client.get(url)
    assert page.status_code == 200 and f'data-session-id="{sid}"' in page.text
    assert "Trainee &lt;b&gt;1&lt;/b&gt;" in page.text and "<b>1</b>" not in page.text
    assert 'id="accept"' in page.text and "/static/live.js" in page.text
    home = client.get("/partials/sessions")
    assert f"/sessions/{sid}" in home.text and "Trainee &lt;b&gt;" in home.text


def test_form_custom_thresholds_and_no_countdown(client: TestClient) -> None:
    form = {
        "profile": "custom",
        "motivation_threshold": "0.4",
        "engagement_threshold": "0.8",
        "learner": "random",
        "no_countdown": "1",
    }
    r = client.post("/sessions", data=form, follow_redirects=False)
    assert r.status_code == 303
    s = client.get("/api/sessions").json()[0]
    assert s["child"] == {"profile": "custom", "motivation_threshold": 0.4, "engagement_threshold": 0.8}
    assert s["countdown_s"] is None


def test_form_errors_are_shown_and_change_nothing(client: TestClient) -> None:
    r = client.post("/sessions", data={"profile": "high", "countdown_s": "100", "name": "keep me"})
    assert r.status_code == 422 and 'role="alert"' in r.text and "countdown_s" in r.text
    assert 'value="keep me"' in r.text
    r = client.post(
        "/sessions", data={"profile": "custom", "motivation_threshold": "2", "engagement_threshold": "0.5"}
    )
    assert r.status_code == 422 and "motivation_threshold" in r.text
    assert client.get("/api/sessions").json() == []


def test_review_of_an_ended_session(client: TestClient) -> None:
    sid = client.post("/api/sessions", json={"learner": "random", "seed": 1, "countdown_s": None}).json()[
        "id"
    ]
    for _ in range(3):
        p = client.get(f"/api/sessions/{sid}/proposal").json()
        client.post(
            f"/api/sessions/{sid}/decisions", json={"proposal_id": p["proposal_id"], "action": "waving"}
        )
    client.post(f"/api/sessions/{sid}/end")
    r = client.get(f"/sessions/{sid}")  # an ended session opens its review
    assert r.status_code == 200 and 'id="review"' in r.text
    for fmt in ("csv", "jsonl", "parquet"):
        assert f"/api/sessions/{sid}/steps?format={fmt}" in r.text
    assert r.text.count("<tr") == 4  # header + 3 steps
    assert client.get(f"/sessions/{sid}/review").status_code == 200


def test_unknown_session_page_is_404(client: TestClient) -> None:
    r = client.get("/sessions/nope")
    assert r.status_code == 404 and "nope" in r.text
    assert client.get("/sessions/nope/review").status_code == 404


def test_static_assets_are_vendored(client: TestClient) -> None:
    for path in (
        "/static/htmx.min.js",
        "/static/htmx-ext-sse.min.js",
        "/static/live.js",
        "/static/charts.js",
        "/static/app.css",
    ):
        assert client.get(path).status_code == 200, path
