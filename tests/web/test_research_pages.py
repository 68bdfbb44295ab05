"""The researcher's study pages: the list, a new study from the form or a file, the board, enrolment
with a link and its QR code, a re-issued link, a withdrawal."""

from __future__ import annotations

import re

from app.config import Settings
from tests.web.conftest import TestClient, add_user, bearer
from tests.web.test_api_studies import STUDY

FORM = {
    "name": "Three ways",
    "protocol": "Supervise the robot.",
    "participants": "2",
    "practice_steps": "0",
    "c0_name": "sparc",
    "c0_learner": "sparc",
    "c0_child": "high",
    "c0_steps": "4",
    "c0_countdown_s": "3",
    "c1_name": "wizard",
    "c1_learner": "wizard",
    "c1_child": "high",
    "c1_steps": "4",
    "c1_countdown_s": "3",
    "c2_name": "",  # an empty row is left out
}
TOML = b"""name = "From a file"
participants = 3
debrief = true
[[conditions]]
name = "sparc"
steps = 5
[[conditions]]
name = "random"
learner = "random"
steps = 5
"""


def test_a_study_is_made_from_the_form_or_a_file_and_refused_in_words(
    client: TestClient, settings: Settings
) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    empty = client.get("/studies", headers=researcher)
    assert empty.status_code == 200 and 'id="no-studies"' in empty.text
    bad = client.post("/studies/new", data={**FORM, "c1_steps": "many"}, headers=researcher)
    assert bad.status_code == 422
    said = "Not created: condition &#39;wizard&#39;: steps must be a whole number in [1, 100000]"
    assert said in bad.text and "got &#39;many&#39;" in bad.text
    assert 'value="Three ways"' in bad.text  # what was typed stays
    twice = client.post("/studies/new", data={**FORM, "c1_name": "sparc"}, headers=researcher)
    assert twice.status_code == 422 and "condition names must differ" in twice.text
    made = client.post("/studies/new", data=FORM, headers=researcher, follow_redirects=False)
    assert made.status_code == 303
    sid = made.headers["location"].rsplit("/", 1)[1]
    study = client.get(f"/api/studies/{sid}", headers=researcher).json()
    assert [c["name"] for c in study["conditions"]] == ["sparc", "wizard"] and study["created_by"] == "res"
    broken = {"study_file": ("s.toml", b"name = ", "text/plain")}
    r = client.post("/studies/new", files=broken, headers=researcher)
    assert r.status_code == 422 and "&#39;s.toml&#39; is not a valid TOML file" in r.text
    unknown = {
        "study_file": ("s.toml", TOML.replace(b"steps = 5\n[", b"steps = 5\nseed = 3\n["), "text/plain")
    }
    r = client.post("/studies/new", files=unknown, headers=researcher)
    assert r.status_code == 422 and "unknown setting seed" in r.text
    r = client.post("/studies/new", files={"study_file": ("s.toml", TOML, "text/plain")}, headers=researcher)
    assert (
        r.status_code == 200
        and "From a file" in r.text
        and "debriefed after the last questionnaire" in r.text
    )
    listed = client.get("/studies", headers=researcher).text
    assert "From a file" in listed and "Three ways" in listed and "0 of 2" in listed
    assert len(client.get("/api/studies", headers=researcher).json()) == 2
    for url in ("/studies", "/studies/new", f"/studies/{sid}"):
        assert client.get(url).status_code == 403  # a trainee


def test_the_study_page_enrols_re_issues_and_withdraws(client: TestClient, settings: Settings) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    sid = client.post("/api/studies", json=STUDY, headers=researcher).json()["id"]
    page = client.get(f"/studies/{sid}", headers=researcher)
    assert page.status_code == 200 and 'id="no-participants"' in page.text
    assert "sparc → wizard → random" in page.text and "none (waits)" in page.text
    enrolled = client.post(f"/studies/{sid}/enrol", data={}, headers=researcher)
    assert enrolled.status_code == 201
    link = re.search(r'id="new-link" value="([^"]+)"', enrolled.text)
    assert link and "/study/join?token=" in link.group(1)
    assert '<svg role="img" aria-label="The participant' in enrolled.text  # the QR code, made here
    assert "<script" not in enrolled.text.split('class="qr"')[1].split("</figure>")[0]
    board = client.get(f"/studies/{sid}/board", headers=researcher).text
    assert 'data-code="P01" data-stage="start"' in board and "one-time link" in board
    again = client.post(f"/studies/{sid}/participants/P01/link", headers=researcher)
    new = re.search(r'id="new-link" value="([^"]+)"', again.text)
    assert again.status_code == 201 and new and new.group(1) != link.group(1)
    ghost = client.post(f"/studies/{sid}/enrol", data={"username": "ghost"}, headers=researcher)
    assert ghost.status_code == 422 and "no user named &#39;ghost&#39;" in ghost.text
    out = client.post(f"/studies/{sid}/participants/P01/withdraw", headers=researcher, follow_redirects=False)
    assert out.status_code == 303
    board = client.get(f"/studies/{sid}/board", headers=researcher).text
    assert 'data-stage="withdrawn"' in board and 'id="withdraw-P01"' not in board
    twice = client.post(f"/studies/{sid}/participants/P01/withdraw", headers=researcher)
    assert twice.status_code == 409 and "withdrawn already" in twice.text
    assert client.get("/studies/nope", headers=researcher).status_code == 404
