"""The world's page routes: the operator's Done / Could not, the emergency stop, the observers form,
the observer page and its post (as the owner, as an observer given the session, as one not given
it, as a role with no supervision), the 409s, and the CSRF token on a signed-in browser's posts."""

from __future__ import annotations

import re
import warnings
from collections.abc import Iterator
from typing import Any

import pytest

from app.config import Settings
from app.live.clock import FakeClock
from app.main import create_app
from tests.web.conftest import PASSWORD, TestClient, add_user, bearer
from tests.web.test_fragments import live_of

HTMX = {"HX-Request": "true"}
WORLD = {"source": "observed", "robot": {"kind": "operator"}, "coach": False}
SEEN = {"performance": "0.3", "engagement": "0.9", "motivation": "0.8"}


def session(client: TestClient, **body: Any) -> str:
    new = {"learner": "random", "seed": 3, "countdown_s": None, **WORLD, **body}
    r = client.post("/api/sessions", json=new)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


@pytest.fixture
def olu(settings: Settings, client: TestClient) -> dict[str, str]:
    """An observer's bearer header (role ``observer``)."""
    return bearer(add_user(settings, "olu", "observer"))


def test_the_operator_answers_done_and_could_not(client: TestClient) -> None:
    sid = session(client)
    assert client.post(f"/sessions/{sid}/observe", data=SEEN, headers=HTMX).status_code == 200
    live = live_of(client)
    live.decide(sid, live.proposal(sid).proposal_id, "waving")
    wrong = client.post(f"/sessions/{sid}/robot", data={"step": "5", "status": "done"}, headers=HTMX)
    assert wrong.status_code == 409 and "step 5 is not the action" in wrong.text
    bad = client.post(f"/sessions/{sid}/robot", data={"step": "0", "status": "maybe"}, headers=HTMX)
    assert bad.status_code == 422 and "Not answered" in bad.text
    done = client.post(f"/sessions/{sid}/robot", data={"step": "0", "status": "done"}, headers=HTMX)
    assert done.status_code == 200 and done.text == ""
    assert "waiting for the child to be observed" in client.get(f"/sessions/{sid}").text
    client.post(f"/sessions/{sid}/observe", data=SEEN, headers=HTMX)
    live.decide(sid, live.proposal(sid).proposal_id, None)
    form = {"step": "1", "status": "failed", "detail": "the arm is stuck"}
    failed = client.post(f"/sessions/{sid}/robot", data=form, follow_redirects=False)
    assert failed.status_code == 303 and failed.headers["location"] == f"/sessions/{sid}"
    page = client.get(f"/sessions/{sid}").text
    assert "the arm is stuck" in page and 'data-status="paused"' in page


def test_the_emergency_stop_pauses_and_says_so_then_an_ended_session_is_409(client: TestClient) -> None:
    sid = session(client)
    r = client.post(f"/sessions/{sid}/stop", headers=HTMX)
    assert r.status_code == 200
    page = client.get(f"/sessions/{sid}").text
    assert 'data-status="paused"' in page and "Emergency stop by tester" in page
    back = client.post(f"/sessions/{sid}/stop", data={"page": "observe"}, follow_redirects=False)
    assert back.status_code == 303 and back.headers["location"] == f"/sessions/{sid}/observe"
    client.post(f"/api/sessions/{sid}/end")
    ended = client.post(f"/sessions/{sid}/stop", headers=HTMX)
    assert ended.status_code == 409 and "Not stopped" in ended.text


def test_the_observers_form_gives_the_session_and_names_a_stranger(
    client: TestClient, olu: dict[str, str]
) -> None:
    sid = session(client)
    page = client.get(f"/sessions/{sid}").text
    assert 'id="observers-names"' in page and f'href="/sessions/{sid}/observe"' in page
    r = client.post(f"/sessions/{sid}/observers", data={"observers": " olu , "}, headers=HTMX)
    assert r.status_code == 200 and r.text == "Observers: olu."
    assert client.get(f"/api/sessions/{sid}/world").json()["observers"] == ["olu"]
    assert 'value="olu"' in client.get(f"/sessions/{sid}").text
    stranger = client.post(f"/sessions/{sid}/observers", data={"observers": "olu, nobody"}, headers=HTMX)
    assert stranger.status_code == 422 and "nobody" in stranger.text
    none = client.post(f"/sessions/{sid}/observers", data={"observers": ""}, headers=HTMX)
    assert none.status_code == 200 and "No observers" in none.text


def test_the_observer_page_and_its_post_as_the_owner(client: TestClient) -> None:
    sid = session(client)
    page = client.get(f"/sessions/{sid}/observe")
    assert page.status_code == 200
    for part in ('id="s-performance"', 'id="s-engagement"', 'id="s-motivation"', 'id="emergency-stop"'):
        assert part in page.text
    assert f'sse-connect="/sessions/{sid}/observe/stream"' in page.text and "<kbd>q</kbd>" in page.text
    assert client.post(f"/sessions/{sid}/observe", data=SEEN, headers=HTMX).status_code == 200
    seen = client.get(f"/api/sessions/{sid}/observations").json()
    assert [(o["source"], o["coder"]) for o in seen] == [("observer", "tester")]
    assert seen[0]["state"] == {"performance": 0.3, "engagement": 0.9, "motivation": 0.8}
    out_of_range = client.post(f"/sessions/{sid}/observe", data={**SEEN, "motivation": "1.5"}, headers=HTMX)
    assert out_of_range.status_code == 422
    plain = client.post(f"/sessions/{sid}/observe", data=SEEN, follow_redirects=False)
    assert plain.status_code == 303 and plain.headers["location"] == f"/sessions/{sid}/observe"


def test_an_observer_given_the_session_codes_it_and_nothing_else(
    client: TestClient, olu: dict[str, str]
) -> None:
    sid = session(client)
    other = session(client)
    live_of(client).give_to_observers(sid, ["olu"])
    assert client.get(f"/sessions/{sid}/observe", headers=olu).status_code == 200
    r = client.post(f"/sessions/{sid}/observe", data=SEEN, headers={**olu, **HTMX})
    assert r.status_code == 200
    assert client.get(f"/api/sessions/{sid}/observations").json()[-1]["coder"] == "olu"
    assert client.post(f"/sessions/{sid}/stop", headers={**olu, **HTMX}).status_code == 200
    assert "Emergency stop by olu" in client.get(f"/sessions/{sid}").text
    # The supervisor's pages and posts are not theirs: 403 where no session is named (their role
    # has no supervision); a route of the session that is not an observer route is 404, as for any
    # session not one's own (the ownership check comes before the role's: app/web/auth.py).
    assert client.get("/", headers=olu).status_code == 403
    assert client.get(f"/sessions/{sid}", headers=olu).status_code == 404
    assert client.get(f"/sessions/{sid}/stream", headers=olu).status_code == 404
    for path, data in (
        (f"/sessions/{sid}/robot", {"step": "0", "status": "done"}),
        (f"/sessions/{sid}/control", {"verb": "resume"}),
    ):
        assert client.post(path, data=data, headers={**olu, **HTMX}).status_code == 404, path
    # A session they were not given is as a missing one: 404.
    assert client.get(f"/sessions/{other}/observe", headers=olu).status_code == 404
    assert client.post(f"/sessions/{other}/observe", data=SEEN, headers={**olu, **HTMX}).status_code == 404
    assert client.post(f"/sessions/{other}/stop", headers={**olu, **HTMX}).status_code == 404
    assert client.get(f"/sessions/{other}/observe/stream", headers=olu).status_code == 404


def test_a_simulated_or_ended_session_has_nothing_to_code_409(client: TestClient) -> None:
    simulated = client.post("/api/sessions", json={"learner": "random", "seed": 1}).json()["id"]
    page = client.get(f"/sessions/{simulated}/observe")
    assert page.status_code == 409 and "child is simulated" in page.text
    r = client.post(f"/sessions/{simulated}/observe", data=SEEN, headers=HTMX)
    assert r.status_code == 409 and "simulated" in r.text
    sid = session(client)
    client.post(f"/api/sessions/{sid}/end")
    ended = client.get(f"/sessions/{sid}/observe")
    assert ended.status_code == 409 and "has ended" in ended.text


def test_the_new_session_form_sets_the_source_and_the_robot(client: TestClient) -> None:
    home = client.get("/").text
    for name in ('name="source"', 'name="robot.kind"', 'name="robot.broker"', 'name="robot.prefix"'):
        assert name in home
    form = {
        "learner": "random",
        "source": "observed",
        "robot.kind": "operator",
        "coach_shown": "1",
        "coach": "1",
    }
    r = client.post("/sessions", data=form, follow_redirects=False)
    assert r.status_code == 303, r.text
    sid = r.headers["location"].rsplit("/", 1)[1]
    world = client.get(f"/api/sessions/{sid}/world").json()
    assert (world["source"], world["robot"]) == ("observed", "operator")
    mqtt = {"learner": "random", "robot.kind": "mqtt"}
    refused = client.post("/sessions", data=mqtt)
    assert refused.status_code == 422 and "broker" in refused.text


# -- a signed-in browser: the posts carry the CSRF token as the page's forms do -------------------


@pytest.fixture
def browser_client(settings: Settings, clock: FakeClock) -> Iterator[TestClient]:
    add_user(settings, "ada", "trainee", PASSWORD)
    add_user(settings, "obi", "observer", PASSWORD)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        app = create_app(settings, clock=clock)
    with TestClient(app) as c:
        yield c


def sign_in(c: TestClient, name: str, next_page: str) -> str:
    r = c.post("/login", data={"username": name, "password": PASSWORD, "next": next_page})
    assert r.status_code == 200, r.text
    found = re.search(r'<meta name="csrf-token" content="([^"]+)">', r.text)
    assert found is not None
    return found.group(1)


def test_page_posts_need_the_csrf_token(browser_client: TestClient) -> None:
    c = browser_client
    csrf = sign_in(c, "ada", "/")
    r = c.post("/api/sessions", json={"learner": "random", **WORLD}, headers={"X-CSRF-Token": csrf})
    sid = r.json()["id"]
    page = c.get(f"/sessions/{sid}").text
    assert page.count(f'name="csrf_token" value="{csrf}"') >= 4  # control, stop, robot answer, observers
    for path in (f"/sessions/{sid}/stop", f"/sessions/{sid}/observe", f"/sessions/{sid}/observers"):
        assert c.post(path, data=SEEN).status_code == 403, path  # no token
    assert (
        c.post(
            f"/sessions/{sid}/observe", data={**SEEN, "csrf_token": csrf}, follow_redirects=False
        ).status_code
        == 303
    )
    assert (
        c.post(f"/sessions/{sid}/observers", data={"observers": "obi", "csrf_token": csrf}).status_code == 200
    )
    c.cookies.clear()
    theirs = sign_in(c, "obi", f"/sessions/{sid}/observe")
    page = c.get(f"/sessions/{sid}/observe").text
    assert page.count(f'name="csrf_token" value="{theirs}"') >= 2  # the observation, the stop (and sign out)
    assert c.post(f"/sessions/{sid}/observe", data=SEEN).status_code == 403
    ok = c.post(f"/sessions/{sid}/observe", data=SEEN, headers={"X-CSRF-Token": theirs, **HTMX})
    assert ok.status_code == 200


def test_the_review_of_an_observed_child_judges_nothing_against_an_expert(client: TestClient) -> None:
    sid = session(client)
    for step in range(3):
        client.post(
            f"/api/sessions/{sid}/observations",
            json={"performance": 0.2, "engagement": 0.7, "motivation": 0.4},
        )
        proposal = client.get(f"/api/sessions/{sid}/proposal").json()
        client.post(f"/api/sessions/{sid}/decisions", json={"proposal_id": proposal["proposal_id"]})
        client.post(f"/api/sessions/{sid}/done", json={"step": step, "status": "done"})
    client.post(
        f"/api/sessions/{sid}/observations", json={"performance": 0.5, "engagement": 0.7, "motivation": 0.4}
    )
    client.post(f"/api/sessions/{sid}/end")
    review = client.get(f"/sessions/{sid}/review")
    assert review.status_code == 200 and "you and the expert" not in review.text
    card = client.get(f"/sessions/{sid}/scorecard")
    assert card.status_code == 200 and 'id="no-expert"' in card.text
    assert "Agreement with the expert" not in card.text
    replay = client.get(f"/sessions/{sid}/replay", params={"step": 1})
    assert replay.status_code == 200 and 'data-quality=""' in replay.text and "tag mistake" not in replay.text
    assert client.get(f"/sessions/{sid}/map.png").headers["content-type"] == "image/png"


def test_an_observer_signs_in_to_the_sessions_given_to_them(
    browser_client: TestClient, client: TestClient, settings: Settings
) -> None:
    add_user(settings, "sam", "observer", PASSWORD)
    given, other = session(client, name="Given to sam"), session(client, name="Not given")
    client.put(f"/api/sessions/{given}/observers", json={"observers": ["sam"]})
    form = {"username": "sam", "password": PASSWORD, "next": "/"}
    signed = browser_client.post("/login", data=form, follow_redirects=False)
    assert signed.status_code == 303 and signed.headers["location"] == "/observe"
    home = browser_client.get("/observe")
    assert home.status_code == 200
    assert f'href="/sessions/{given}/observe"' in home.text and other not in home.text
    assert browser_client.get("/").status_code == 403  # the studio's home is not an observer's
