"""The smaller points of the trial: unknown addresses, whose sessions, long names, learners' words."""

from __future__ import annotations

import re

from app.domain import NAME_MAX, LearnerName
from tests.web.conftest import TestClient, add_user, bearer
from tests.web.test_api import create

HTML = {"Accept": "text/html,application/xhtml+xml"}


def test_an_unknown_address_is_a_page_for_a_browser_and_json_for_a_script(client: TestClient) -> None:
    page = client.get("/no/such/place", headers=HTML)
    assert page.status_code == 404 and page.headers["content-type"].startswith("text/html")
    assert "There is no page at /no/such/place" in page.text
    script = client.get("/no/such/place", headers={"Accept": "application/json"})
    assert script.status_code == 404 and script.json() == {"detail": "Not Found"}
    api = client.get("/api/no-such-thing", headers=HTML)
    assert api.status_code == 404 and api.json() == {"detail": "Not Found"}  # the API answers JSON


def test_a_researchers_list_says_whose_each_session_is(client: TestClient, settings: object) -> None:
    create(client, name="the tester's")
    own = client.get("/partials/sessions").text
    assert "Owner" not in own  # a trainee sees their own sessions only
    token = add_user(settings, "rita", "researcher")  # type: ignore[arg-type]
    listed = client.get("/partials/sessions", headers=bearer(token)).text
    assert re.search(r'data-label="Owner">tester<', listed) and ">Owner</th>" in listed


def test_a_long_name_is_refused_without_being_echoed_in_full(client: TestClient) -> None:
    name = "n" * 5000
    r = client.post("/sessions", data={"name": name, "profile": "high", "learner": "random"})
    assert r.status_code == 422
    assert f"at most {NAME_MAX} characters" in r.text
    assert name not in r.text  # neither in the message nor in the form shown again
    assert client.get("/api/sessions").json() == []  # nothing was made


def test_every_learner_on_the_form_has_words(client: TestClient) -> None:
    page = client.get("/").text
    for name in LearnerName.values():
        said = re.search(rf"<li><b>{name}</b>: ([^<]*)</li>", page)
        assert said is not None and said.group(1).strip(), name
