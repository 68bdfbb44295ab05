"""Signing in under attack, over HTTP against a real server (issue 31's findings 1, 2, 6 and 7).

Parallel guesses are counted before their argon2 check; a flood of sign-ins waits for the few
password workers (or is refused before any hashing) without holding the server's threads; the
limits are per name and address, so bad tries from elsewhere never lock the right person out, and
``X-Forwarded-For`` counts only from a trusted proxy. The other addresses are real: a client binds
127.0.0.2, 127.0.0.3, … (all of 127.0.0.0/8 is loopback).
"""

from __future__ import annotations

import re
import threading
import uuid
from collections import Counter
from collections.abc import Iterator

import httpx
import pytest

from app.accounts import AccountService
from app.accounts.throttle import LIMITS
from app.config import Settings
from app.live.clock import FakeClock
from app.main import create_app
from app.server import ServerThread
from tests.web.conftest import PASSWORD, TestClient, add_user, bearer

ALLOWED = LIMITS["name+address"].failures


def http(server: ServerThread, address: str = "127.0.0.1") -> httpx.Client:
    """A client whose connections come from ``address``."""
    transport = httpx.HTTPTransport(local_address=address)
    return httpx.Client(base_url=server.url, transport=transport, timeout=120)


def login(client: httpx.Client, name: str, password: str, **headers: str) -> httpx.Response:
    form = {"username": name, "password": password, "next": "/"}
    return client.post("/login", data=form, headers=headers, follow_redirects=False)


def in_parallel(count: int, request: object) -> list[httpx.Response]:
    """``request(i)`` for ``i`` in ``range(count)``, all released at once; the answers in order."""
    start = threading.Barrier(count)
    answers: list[httpx.Response | None] = [None] * count

    def run(i: int) -> None:
        start.wait()
        answers[i] = request(i)  # type: ignore[operator]

    threads = [threading.Thread(target=run, args=(i,)) for i in range(count)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(a is not None for a in answers)
    return answers  # type: ignore[return-value]


def accounts_of(server: ServerThread) -> AccountService:
    return server.server.config.app.state.services.accounts  # type: ignore[no-any-return]


@pytest.fixture
def ada_server(settings: Settings) -> Iterator[ServerThread]:
    """A real server whose user ``ada`` has the password :data:`PASSWORD`; ``server.token`` is hers."""
    token = add_user(settings, "ada", "trainee", PASSWORD)
    server = ServerThread(settings).start()
    server.token = token  # type: ignore[attr-defined]
    yield server
    server.stop()


def test_parallel_guesses_are_counted_before_they_are_checked(ada_server: ServerThread) -> None:
    """Finding 1: 30 parallel guesses for one name from one address were all checked (29 × 401)."""
    guesses = 30
    with http(ada_server) as client:
        answers = in_parallel(guesses, lambda i: login(client, "ada", f"guess number {i}"))
        statuses = Counter(a.status_code for a in answers)
        assert statuses == {401: ALLOWED, 429: guesses - ALLOWED}
        assert all(int(a.headers["retry-after"]) > 0 for a in answers if a.status_code == 429)
        assert login(client, "ada", PASSWORD).status_code == 429  # this address has had its tries
    with http(ada_server, "127.0.0.2") as elsewhere:
        assert login(elsewhere, "ada", PASSWORD).status_code == 303


def test_a_flood_of_sign_ins_waits_for_a_few_workers_and_holds_nobody_else(settings: Settings) -> None:
    """Finding 2: 40 sign-ins with random names took a token-holder's ``GET /api/me`` to 15.5 s.

    Both password workers are held busy here, so that every sign-in is either queued or refused
    at the moment the token-holder asks: the answer comes while they wait, and no more than the
    workers ever hash at once.
    """
    workers, queue, flood = 2, 4, 40
    token = add_user(settings, "ada", "trainee", PASSWORD)
    tight = settings.model_copy(update={"password_workers": workers, "password_queue": queue})
    with ServerThread(tight) as server, http(server) as client:
        work = accounts_of(server).work
        gate = threading.Event()
        held = [work.submit(gate.wait) for _ in range(workers)]
        answered = threading.Semaphore(0)
        answers: list[httpx.Response] = []

        def sign_in(i: int) -> None:
            answers.append(login(client, f"nobody-{uuid.uuid4().hex[:8]}", f"random guess {i}"))
            answered.release()

        threads = [threading.Thread(target=sign_in, args=(i,)) for i in range(flood)]
        for t in threads:
            t.start()
        try:
            for _ in range(flood - queue):  # the refused ones are answered at once
                assert answered.acquire(timeout=120)
            me = client.get("/api/me", headers=bearer(token))
            assert me.status_code == 200 and me.json()["username"] == "ada"
            assert work.waiting == queue and work.running == workers  # asked while they waited
        finally:
            gate.set()
        for t in threads:
            t.join()
        assert all(h.result(timeout=60) for h in held)
    statuses = Counter(a.status_code for a in answers)
    assert statuses == {429: flood - queue, 401: queue}
    refused = [a for a in answers if a.status_code == 429]
    assert all(int(a.headers["retry-after"]) >= 1 and "busy" in a.text for a in refused)
    assert work.peak == workers and work.refused == flood - queue


def test_bad_tries_from_elsewhere_never_lock_the_right_person_out(ada_server: ServerThread) -> None:
    """Finding 6: five bad tries for ada from five addresses, then her password from a sixth → 429."""
    for i in range(2, 2 + ALLOWED):
        with http(ada_server, f"127.0.0.{i}") as client:
            assert login(client, "ada", f"guess number {i}").status_code == 401
    with http(ada_server, "127.0.0.9") as hers:
        assert login(hers, "ada", PASSWORD).status_code == 303


def test_x_forwarded_for_is_ignored_unless_from_a_trusted_proxy(ada_server: ServerThread) -> None:
    """Finding 6: uvicorn believed ``X-Forwarded-For`` from loopback, so a local client chose the
    address the throttle counted."""
    with http(ada_server, "127.0.0.3") as client:
        for i in range(ALLOWED):
            answer = login(client, "ada", f"guess number {i}", **{"X-Forwarded-For": f"203.0.113.{i}"})
            assert answer.status_code == 401
        again = login(client, "ada", PASSWORD, **{"X-Forwarded-For": "203.0.113.99"})
        assert again.status_code == 429  # every try counted against 127.0.0.3, whatever it claimed


def test_a_trusted_proxy_names_the_client(settings: Settings) -> None:
    add_user(settings, "ada", "trainee", PASSWORD)
    behind = settings.model_copy(update={"trusted_proxies": ("127.0.0.1",)})
    with ServerThread(behind) as server, http(server) as proxy:
        for i in range(ALLOWED):
            answer = login(proxy, "ada", f"guess number {i}", **{"X-Forwarded-For": "203.0.113.7"})
            assert answer.status_code == 401
        assert login(proxy, "ada", PASSWORD, **{"X-Forwarded-For": "203.0.113.7"}).status_code == 429
        assert login(proxy, "ada", PASSWORD, **{"X-Forwarded-For": "203.0.113.8"}).status_code == 303
        with http(server, "127.0.0.4") as untrusted:  # not the proxy: its header is not believed
            for i in range(ALLOWED):
                assert (
                    login(
                        untrusted, "ada", f"guess {i} again", **{"X-Forwarded-For": f"198.51.100.{i}"}
                    ).status_code
                    == 401
                )
            assert (
                login(untrusted, "ada", PASSWORD, **{"X-Forwarded-For": "198.51.100.99"}).status_code == 429
            )


def test_bad_proxy_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="trusted_proxies are IP addresses or networks"):
        Settings(trusted_proxies="10.0.0.1, proxy.example")  # type: ignore[arg-type]
    assert Settings(trusted_proxies="10.0.0.1, 10.1.0.0/16").trusted_proxies == ("10.0.0.1", "10.1.0.0/16")  # type: ignore[arg-type]


# -- changing a password -----------------------------------------------------------------------------


def signed_in(client: TestClient) -> str:
    """Sign ``ada`` in through the form; the password page's CSRF token."""
    r = client.post("/login", data={"username": "ada", "password": PASSWORD, "next": "/"})
    assert r.status_code == 200 and r.url.path == "/", r.text
    page = client.get("/account/password")
    assert 'name="current"' in page.text  # she has a password: the form asks for it
    found = re.search(r'name="csrf_token" value="([^"]+)"', page.text)
    assert found is not None
    return found.group(1)


def test_a_token_cannot_change_a_password(settings: Settings, clock: FakeClock) -> None:
    """Finding 7: ``POST /account/password`` with a script's token changed it and signed browsers out."""
    token = add_user(settings, "ada", "trainee", PASSWORD)
    new = {"current": PASSWORD, "password": "taken over now", "again": "taken over now"}
    with TestClient(create_app(settings, clock=clock)) as browser:
        signed_in(browser)
        r = browser.post("/account/password", data=new, headers=bearer(token), follow_redirects=False)
        assert r.status_code == 403 and "not with a token" in r.json()["detail"]
        assert browser.get("/api/me").json()["via"] == "cookie"  # her browser is still signed in
        browser.cookies.clear()
        assert browser.post("/login", data={"username": "ada", "password": PASSWORD}).url.path == "/"


def test_a_browser_changes_its_password_with_the_current_one(settings: Settings, clock: FakeClock) -> None:
    add_user(settings, "ada", "trainee", PASSWORD)
    with TestClient(create_app(settings, clock=clock)) as browser:
        csrf = signed_in(browser)
        new = {"password": "a new good password", "again": "a new good password", "csrf_token": csrf}
        missing = browser.post("/account/password", data=new)
        assert missing.status_code == 422 and "current password is needed" in missing.text
        wrong = browser.post("/account/password", data={**new, "current": "not it at all"})
        assert wrong.status_code == 422 and "current password is wrong" in wrong.text
        done = browser.post("/account/password", data={**new, "current": PASSWORD})
        assert done.status_code == 200 and done.url.path == "/"
        assert browser.get("/api/me").json()["username"] == "ada"
        browser.cookies.clear()
        old = browser.post("/login", data={"username": "ada", "password": PASSWORD}, follow_redirects=False)
        assert old.status_code == 401
        again = {"username": "ada", "password": "a new good password"}
        assert browser.post("/login", data=again, follow_redirects=False).status_code == 303
