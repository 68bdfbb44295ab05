"""``/people``: an admin adds, lists, resets and removes people through the page, with the same
checks as ``sparc users``; CSRF as every form; participants shown by their study and code."""

from __future__ import annotations

from app.config import Settings
from tests.web.conftest import TestClient, add_user, bearer
from tests.web.test_api_studies import STUDY


def test_an_admin_manages_people_from_the_page(client: TestClient, settings: Settings) -> None:
    admin = bearer(add_user(settings, "boss", "admin"))
    researcher = bearer(add_user(settings, "rita", "researcher"))
    sid = client.post("/api/studies", json=STUDY, headers=researcher).json()["id"]
    client.post(f"/api/studies/{sid}/participants", json={}, headers=researcher)
    page = client.get("/people", headers=admin)
    assert page.status_code == 200
    assert f"P01 · {STUDY['name']}" in page.text and f"p01.{sid[:12]}</th>" not in page.text
    added = client.post("/people", data={"username": "tom", "role": "trainee", "password": ""}, headers=admin)
    assert added.status_code == 200 and "Added tom (trainee, no password: tokens only)." in added.text
    for bad, said in (
        ({"username": "Tom Smith", "role": "trainee"}, "Not done:"),
        ({"username": "ann", "role": "emperor"}, "emperor"),
        ({"username": "ann", "role": "trainee", "password": "short"}, "password"),
        ({"username": "tom", "role": "trainee"}, "tom"),
    ):
        r = client.post("/people", data=bad, headers=admin)
        assert r.status_code == 422 and said in r.text and "Not done:" in r.text, bad
    names = [u["username"] for u in client.get("/api/users", headers=admin).json()]
    assert "ann" not in names and "tom" in names
    reset = client.post("/people/tom/password", data={"password": "a brand new password"}, headers=admin)
    assert reset.status_code == 200 and "The password of tom is set" in reset.text
    signed = TestClient(client.app).post(
        "/login", data={"username": "tom", "password": "a brand new password"}, follow_redirects=False
    )
    assert signed.status_code == 303
    short = client.post("/people/tom/password", data={"password": "short"}, headers=admin)
    assert short.status_code == 422 and "Not done:" in short.text
    gone = client.post("/people/tom/remove", headers=admin)
    assert gone.status_code == 200 and "Removed tom" in gone.text
    assert "tom" not in [u["username"] for u in client.get("/api/users", headers=admin).json()]
    last = client.post("/people/boss/remove", headers=admin)
    assert last.status_code == 409 and "last admin" in last.text
    for who in (researcher, {}):  # a researcher, the trainee
        assert client.get("/people", headers=who).status_code == 403
        assert (
            client.post("/people", data={"username": "eve", "role": "admin"}, headers=who).status_code == 403
        )
    assert "eve" not in [u["username"] for u in client.get("/api/users", headers=admin).json()]


def test_the_page_s_forms_need_the_csrf_token(client: TestClient, settings: Settings) -> None:
    add_user(settings, "boss", "admin", "the admin's long password")
    browser = TestClient(client.app)
    browser.post("/login", data={"username": "boss", "password": "the admin's long password"})
    page = browser.get("/people")
    token = page.text.split('name="csrf_token" value="')[1].split('"')[0]
    refused = browser.post("/people", data={"username": "zed", "role": "trainee"})
    assert refused.status_code == 403 and "CSRF" in refused.text
    done = browser.post("/people", data={"username": "zed", "role": "trainee", "csrf_token": token})
    assert done.status_code == 200 and "Added zed" in done.text
