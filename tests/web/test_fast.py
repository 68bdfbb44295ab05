"""The decision's fast path (``app/web/fast.py``): it answers every request exactly as the route does.

Each refusal is sent twice to one app: first with the token checked lately (the fast path answers,
``app.state.fast.served`` counts it), then with the kept tokens forgotten, so the router's check
reads the token from the database and the FastAPI route answers (``passed["token not kept"]``).
The two answers must be the same bytes: status, headers and body.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from app.config import Settings
from app.live.clock import FakeClock
from app.main import create_app
from app.store import Store, open_database
from app.web.fast import FastDecisions
from tests.web.conftest import TestClient, add_user, bearer
from tests.web.test_api import OTHER, create, proposal


def answer(r: httpx.Response) -> tuple[int, list[tuple[bytes, bytes]], bytes]:
    return r.status_code, list(r.headers.raw), r.content


def url(sid: str) -> str:
    return f"/api/sessions/{sid}/decisions"


def fast_then_route(client: TestClient, sid: str, body: Any, **kw: Any) -> httpx.Response:
    """Send the request through the fast path, then through the route; the same answer, returned."""
    stats = client.app.state.fast  # type: ignore[attr-defined]
    served, passed = stats.served, stats.passed["token not kept"]
    fast = client.post(url(sid), json=body, **kw)
    assert stats.served == served + 1, "the fast path did not answer"
    client.app.state.services.tokens.forget()  # type: ignore[attr-defined]
    route = client.post(url(sid), json=body, **kw)
    assert (stats.served, stats.passed["token not kept"]) == (served + 1, passed + 1)
    assert answer(fast) == answer(route)
    return fast


def warm(client: TestClient, token: str) -> None:
    """Have the token checked (and so kept), as a script's first request does."""
    assert client.get("/api/me", headers=bearer(token)).status_code == 200


def test_a_script_s_decisions_take_the_fast_path_and_commit_before_the_answer(
    client: TestClient, settings: Settings
) -> None:
    stats = client.app.state.fast  # type: ignore[attr-defined]
    sid = create(client)["id"]
    p = proposal(client, sid)
    r = client.post(url(sid), json={"proposal_id": p["proposal_id"], "action": OTHER[p["action"]]})
    assert r.status_code == 200 and stats.served == 1
    # Another connection to the file sees the step: it was committed before the answer.
    store = Store(open_database(settings.database_url))
    try:
        (step,) = store.steps(sid)
        assert (step.proposal_id, step.decided_by, step.intervened) == (p["proposal_id"], "tester", True)
    finally:
        store.close()
    nxt = r.json()["next_proposal"]
    assert client.post(url(sid), json={"proposal_id": nxt["proposal_id"]}).json()["step"] == 1
    assert stats.served == 2


def test_an_identical_repeat_is_answered_the_same_by_both(client: TestClient) -> None:
    sid = create(client)["id"]
    p = proposal(client, sid)
    body = {"proposal_id": p["proposal_id"], "action": OTHER[p["action"]]}
    first = client.post(url(sid), json=body)
    again = fast_then_route(client, sid, body)
    assert answer(again) == answer(first) and again.status_code == 200
    assert client.get(f"/api/sessions/{sid}").json()["step"] == 1


def test_conflicts_are_the_route_s_409(client: TestClient, clock: FakeClock) -> None:
    sid = create(client)["id"]
    p = proposal(client, sid)
    r = fast_then_route(client, sid, {"proposal_id": "not-one-of-ours", "action": None})
    assert r.status_code == 409 and "not pending" in r.json()["detail"]
    client.post(url(sid), json={"proposal_id": p["proposal_id"], "action": None})
    r = fast_then_route(client, sid, {"proposal_id": p["proposal_id"], "action": OTHER[p["action"]]})
    assert r.status_code == 409 and "already decided" in r.json()["detail"]
    late = proposal(client, sid)
    clock.advance(3.01)
    r = fast_then_route(client, sid, {"proposal_id": late["proposal_id"], "action": None})
    assert r.status_code == 409 and "timed out" in r.json()["detail"]
    assert client.post(f"/api/sessions/{sid}/pause").status_code == 200
    pending = proposal_id_of(client, sid)
    r = fast_then_route(client, sid, {"proposal_id": pending, "action": None})
    assert r.status_code == 409 and "paused" in r.json()["detail"]


def proposal_id_of(client: TestClient, sid: str) -> str:
    return str(client.get(f"/api/sessions/{sid}").json()["pending_proposal_id"])


def test_an_ended_session_is_answered_by_the_route(client: TestClient) -> None:
    sid = create(client)["id"]
    pid = proposal(client, sid)["proposal_id"]
    assert client.post(f"/api/sessions/{sid}/end").status_code == 200
    stats = client.app.state.fast  # type: ignore[attr-defined]
    r = client.post(url(sid), json={"proposal_id": pid})
    assert r.status_code == 409 and "ended" in r.json()["detail"]
    assert stats.served == 0 and stats.passed["not in memory"] == 1  # its owner is in the database


def test_an_accept_in_a_wizard_session_is_the_route_s_422(client: TestClient) -> None:
    sid = create(client, condition="wizard")["id"]
    pid = proposal(client, sid)["proposal_id"]
    r = fast_then_route(client, sid, {"proposal_id": pid, "action": None})
    assert r.status_code == 422 and "wizard" in r.json()["detail"]


def test_someone_else_s_session_is_404_and_a_researcher_s_change_403(
    client: TestClient, settings: Settings
) -> None:
    sid = create(client)["id"]
    body = {"proposal_id": proposal(client, sid)["proposal_id"], "action": None}
    for name, role, status in (("other", "trainee", 404), ("reader", "researcher", 403)):
        token = add_user(settings, name, role)
        warm(client, token)
        r = fast_then_route(client, sid, body, headers=bearer(token))
        assert r.status_code == status, r.text
    assert client.get(f"/api/sessions/{sid}").json()["step"] == 0


BAD_BODIES = [
    b'{"proposal_id": "PID", "action": "dance"}',
    b'{"action": null}',
    b'{"proposal_id": "", "action": null}',
    b'{"proposal_id": "PID", "action": 1}',
    b'{"proposal_id": "PID", "action": null, "extra": 1}',
    b'{"proposal_id": "PID", "response_time_ms": NaN}',
    b'{"proposal_id": "PID", "response_time_ms": true}',
    b'{"proposal_id": "PID",',
    b"",
]


@pytest.mark.parametrize("content", BAD_BODIES)
def test_a_body_the_schema_refuses_goes_to_the_route_whole(client: TestClient, content: bytes) -> None:
    sid = create(client)["id"]
    content = content.replace(b"PID", proposal(client, sid)["proposal_id"].encode())
    headers = {"Content-Type": "application/json"}
    stats = client.app.state.fast  # type: ignore[attr-defined]
    r = client.post(url(sid), content=content, headers=headers)
    assert r.status_code == 422 and r.json()["detail"], r.text
    assert stats.served == 0 and stats.passed["invalid body"] == 1
    client.app.state.services.tokens.forget()  # type: ignore[attr-defined]
    assert answer(client.post(url(sid), content=content, headers=headers)) == answer(r)


def test_a_utf_16_body_the_schema_cannot_read_is_decided_by_the_route(client: TestClient) -> None:
    sid = create(client)["id"]
    pid = proposal(client, sid)["proposal_id"]
    content = f'{{"proposal_id": "{pid}"}}'.encode("utf-16")
    r = client.post(url(sid), content=content, headers={"Content-Type": "application/json"})
    assert r.status_code == 200 and r.json()["step"] == 0  # FastAPI's json.loads reads UTF-16
    stats = client.app.state.fast  # type: ignore[attr-defined]
    assert stats.served == 0 and stats.passed["invalid body"] == 1


@pytest.mark.parametrize(
    ("kw", "reason"),
    [
        ({"headers": {"Authorization": "Bearer not-a-token"}}, "token not kept"),
        ({"headers": {"Authorization": "Basic dGVzdGVyOng="}}, "token not kept"),
        ({"headers": {"Content-Type": "text/plain"}}, "content type"),
        ({"params": {"x": "1"}}, "query string or root path"),
    ],
)
def test_what_the_fast_path_is_unsure_of_goes_to_the_route(
    client: TestClient, kw: dict[str, Any], reason: str
) -> None:
    sid = create(client)["id"]
    content = b'{"proposal_id": "%s"}' % proposal(client, sid)["proposal_id"].encode()
    headers = {"Content-Type": "application/json", **kw.pop("headers", {})}
    r = client.post(url(sid), content=content, headers=headers, **kw)
    stats = client.app.state.fast  # type: ignore[attr-defined]
    assert stats.served == 0 and stats.passed[reason] == 1
    assert r.status_code in (200, 401, 422), r.text


def test_an_unknown_session_and_no_token_are_the_route_s(
    client: TestClient, anonymous: TestClient, token: str
) -> None:
    warm(client, token)
    r = client.post(url("nope"), json={"proposal_id": "x"})
    assert r.status_code == 404 and client.app.state.fast.passed["not in memory"] == 1  # type: ignore[attr-defined]
    r = anonymous.post(url("nope"), json={"proposal_id": "x"})
    assert r.status_code == 401 and r.headers["www-authenticate"] == 'Bearer realm="sparc"'


def test_a_body_over_the_limit_is_413_before_the_fast_path(client: TestClient) -> None:
    sid = create(client)["id"]
    r = client.post(url(sid), json={"proposal_id": "x" * 70_000})
    assert r.status_code == 413 and "too large" in r.json()["detail"]
    assert client.app.state.fast.served == 0  # type: ignore[attr-defined]
    assert r.headers["x-content-type-options"] == "nosniff"  # the guard's headers, as on every answer


@pytest.fixture
def leased(settings: Settings, clock: FakeClock, token: str) -> Iterator[TestClient]:
    """The app with leases (several processes on one database); renewals every 20 min."""
    leasing = settings.model_copy(update={"lease_s": 3600.0, "server_id": "a"})
    with TestClient(create_app(leasing, clock=clock), headers=bearer(token)) as c:
        yield c


def test_a_lost_lease_is_the_route_s_409_not_owner(leased: TestClient, clock: FakeClock) -> None:
    sid = create(leased, countdown_s=None)["id"]
    pid = proposal(leased, sid)["proposal_id"]
    clock.advance(3601)  # this process stalled past its lease: it must not decide any more
    r = fast_then_route(leased, sid, {"proposal_id": pid, "action": None})
    assert r.status_code == 409 and "no longer holds the lease" in r.json()["detail"]


def test_switched_off_every_decision_goes_through_fastapi(
    settings: Settings, clock: FakeClock, token: str
) -> None:
    off = settings.model_copy(update={"fast_decisions": False})
    app = create_app(off, clock=clock)
    assert app.fast is None and all(m.cls is not FastDecisions for m in app.user_middleware)
    with TestClient(app, headers=bearer(token)) as c:
        sid = create(c)["id"]
        p = proposal(c, sid)
        r = c.post(url(sid), json={"proposal_id": p["proposal_id"], "action": None})
        assert r.status_code == 200 and r.json()["next_proposal"]["step"] == 1
        assert app.state.fast.served == 0 and not app.state.fast.passed


def test_a_decision_runs_in_the_event_loop_s_thread_unless_switched_off(
    client: TestClient, settings: Settings, clock: FakeClock, token: str
) -> None:
    inline = client.app.state.services.inline  # type: ignore[attr-defined]
    inline.budget_s = 60.0  # where a decision can start is what is tested, not how long it took
    sid = create(client)["id"]
    first = client.post(url(sid), json={"proposal_id": proposal(client, sid)["proposal_id"]})
    assert (inline.ran, inline.handed) == (0, 1)  # the session's first accept: on a worker, timed
    fast = client.post(url(sid), json={"proposal_id": first.json()["next_proposal"]["proposal_id"]})
    client.app.state.services.tokens.forget()  # type: ignore[attr-defined]
    route = client.post(url(sid), json={"proposal_id": fast.json()["next_proposal"]["proposal_id"]})
    assert (first.status_code, fast.status_code, route.status_code) == (200, 200, 200)
    assert route.json()["step"] == 2
    assert (inline.ran, inline.handed) == (2, 1)  # the fast path's and the route's, both here
    off = settings.model_copy(update={"inline_decisions": False})
    with TestClient(create_app(off, clock=clock), headers=bearer(token)) as c:
        sid = create(c)["id"]
        r = c.post(url(sid), json={"proposal_id": proposal(c, sid)["proposal_id"], "action": None})
        assert r.status_code == 200 and r.json()["step"] == 0
        off_inline = c.app.state.services.inline  # type: ignore[attr-defined]
        assert (off_inline.ran, off_inline.handed) == (0, 1)
