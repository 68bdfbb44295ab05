"""Findings about the server itself: storage failures, a database file deleted under it, connections.

Storage that cannot write is 503 with ``Retry-After`` (it was 409/422), and no decision is
acknowledged once the database file is gone (they were, and were lost at the next start).
uvicorn (with ``app.server.HeadGuard``) closes idle and half-sent connections and refuses a huge
request head.
"""

from __future__ import annotations

import shutil
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from sqlalchemy import event

from app.config import Settings
from app.live.clock import FakeClock
from app.main import create_app
from app.server import ServerThread
from app.store import Store, open_database
from tests.web.conftest import TestClient, add_user, bearer

SESSION = {"learner": "random", "seed": 3, "countdown_s": None}


def decide(client: TestClient, sid: str, pid: str | None = None) -> httpx.Response:
    """Accept the proposal ``pid``, by default the pending one read first (with the database file
    gone, pass one from an earlier answer: a read that needs the database, as ``GET
    /api/sessions/{id}`` does, is a 503 too)."""
    if pid is None:
        pid = client.get(f"/api/sessions/{sid}").json()["pending_proposal_id"]
    return client.post(f"/api/sessions/{sid}/decisions", json={"proposal_id": pid})


def db_file(settings: Settings) -> Path:
    return Path(settings.database_url.removeprefix("sqlite:///"))


def test_a_deleted_database_file_acknowledges_no_decision(client: TestClient, settings: Settings) -> None:
    created = client.post("/api/sessions", json=SESSION).json()
    sid = created["id"]
    first = decide(client, sid, created["pending_proposal_id"])
    assert first.status_code == 200
    kept = db_file(settings).with_suffix(".kept")
    shutil.copy(db_file(settings), kept)  # what an operator might restore (WAL already checkpointed?)
    db_file(settings).unlink()
    r = decide(client, sid, first.json()["next_proposal"]["proposal_id"])
    assert r.status_code == 503 and r.headers["retry-after"]
    assert "deleted" in r.json()["detail"] and "nothing was changed" in r.json()["detail"]
    assert client.get(f"/api/sessions/{sid}").status_code == 503  # nor a read that needs it
    page = client.post("/sessions", data={"learner": "random"})
    assert page.status_code == 503 and "Nothing was lost" in page.text
    assert client.post("/api/sessions", json=SESSION).status_code == 503


def test_a_replaced_database_file_is_noticed(client: TestClient, settings: Settings) -> None:
    created = client.post("/api/sessions", json=SESSION).json()
    other = db_file(settings).with_name("other.db")
    shutil.copy(db_file(settings), other)
    other.replace(db_file(settings))  # a new file (inode) under the same name
    r = decide(client, created["id"], created["pending_proposal_id"])
    assert r.status_code == 503 and "replaced" in r.json()["detail"]


def test_a_full_disk_is_503_and_loses_nothing(client: TestClient) -> None:
    sid = client.post("/api/sessions", json=SESSION).json()["id"]
    db = client.app.state.services.store.db  # type: ignore[attr-defined]
    with db.engine.connect() as conn:
        pages = conn.exec_driver_sql("PRAGMA page_count").scalar()

    @event.listens_for(db.engine, "connect")
    def full(dbapi_connection: object, _record: object) -> None:  # SQLite's own "database or disk is full"
        dbapi_connection.execute(f"PRAGMA max_page_count = {pages}")  # type: ignore[attr-defined]

    db.engine.dispose()
    acknowledged = 0
    for _ in range(500):
        r = decide(client, sid)
        if r.status_code != 200:
            break
        acknowledged += 1
    assert r.status_code == 503 and "full" in r.json()["detail"] and r.headers["retry-after"]
    event.remove(db.engine, "connect", full)
    db.engine.dispose()
    assert client.get(f"/api/sessions/{sid}").json()["step"] == acknowledged  # every 200 is stored
    assert len(client.get(f"/api/sessions/{sid}/steps").json()) == acknowledged


def test_after_a_restart_every_acknowledged_decision_is_there(settings: Settings, clock: FakeClock) -> None:
    token = add_user(settings, "ada")
    with TestClient(create_app(settings, clock=clock), headers=bearer(token)) as c:
        sid = c.post("/api/sessions", json=SESSION).json()["id"]
        done = sum(decide(c, sid).status_code == 200 for _ in range(20))
    store = Store(open_database(settings.database_url))
    try:
        assert store.get_session(sid).step_count == done == 20
    finally:
        store.close()


# -- connections ---------------------------------------------------------------------------------


@pytest.fixture
def strict_server(settings: Settings) -> Iterator[ServerThread]:
    tight = settings.model_copy(
        update={"request_head_timeout_s": 1.0, "keep_alive_s": 1.0, "max_header_bytes": 8192}
    )
    server = ServerThread(tight).start()
    yield server
    server.stop()


def connect(server: ServerThread) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", server.port))
    s.settimeout(20)  # a bound on the test, not a measurement: the server closes in about 1 s
    return s


def closed_by_server(s: socket.socket) -> bool:
    """Whether the server closes the connection within the socket's timeout, whatever it still
    sends before (the rest of an answer already begun may come in several segments)."""
    try:
        while s.recv(65536):
            pass
    except ConnectionResetError:
        return True
    except TimeoutError:
        return False
    return True


def test_idle_and_half_sent_connections_are_closed(strict_server: ServerThread) -> None:
    idle, half, kept = connect(strict_server), connect(strict_server), connect(strict_server)
    half.sendall(b"GET /docs HTTP/1.1\r\nHost: 127.0.0.1\r\n")  # and then nothing
    kept.sendall(b"GET /docs HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    assert kept.recv(12).startswith(b"HTTP/1.1 200")
    for s in (idle, half):
        assert closed_by_server(s)
        s.close()
    kept.close()


def test_a_huge_request_head_is_refused(strict_server: ServerThread) -> None:
    s = connect(strict_server)
    try:
        s.sendall(b"GET /docs HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + b"a" * 60_000)
        answer = s.recv(100)
    except (BrokenPipeError, ConnectionResetError):
        answer = b""
    finally:
        s.close()
    assert answer == b"" or answer.startswith(b"HTTP/1.1 431")
    ok = connect(strict_server)
    ok.sendall(b"GET /docs HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Small: " + b"a" * 1000 + b"\r\n\r\n")
    assert ok.recv(12).startswith(b"HTTP/1.1 200")
    ok.close()


def test_a_head_too_large_sent_whole_is_refused_and_one_in_two_parts_is_not(
    strict_server: ServerThread,
) -> None:
    big = connect(strict_server)
    try:
        big.sendall(b"GET /docs HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + b"a" * 9000 + b"\r\n\r\n")
        answer = big.recv(100)
    except (BrokenPipeError, ConnectionResetError):
        answer = b""
    finally:
        big.close()
    assert answer == b"" or answer.startswith(b"HTTP/1.1 431")  # the bound is 8 KiB here
    ok = connect(strict_server)
    ok.sendall(b"GET /docs HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Half: " + b"a" * 3000)
    ok.sendall(b"a" * 3000 + b"\r\n\r\n")
    assert ok.recv(12).startswith(b"HTTP/1.1 200")
    ok.close()


def test_the_head_clock_stops_at_the_head_and_starts_again_with_the_next(strict_server: ServerThread) -> None:
    body = b"username=nobody&password=wrong"
    # A whole head now, its body only once the head timeout has passed.
    with connect(strict_server) as slow, connect(strict_server) as idle:
        slow.sendall(
            b"POST /login HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/x-www-form-urlencoded\r\n"
            b"Content-Length: " + str(len(body)).encode() + b"\r\n\r\n"
        )
        assert closed_by_server(idle)  # opened after ``slow``: its head timeout passed, and so did slow's
        slow.sendall(body)
        assert slow.recv(9).startswith(b"HTTP/1.1 ")  # the body's time is not the head's
        # The next request's head on the same connection has a clock of its own: half of one is
        # closed (uvicorn's keep-alive timer stopped at its first byte). The rest of the answer
        # above is read on the way.
        slow.sendall(b"GET /docs HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        assert closed_by_server(slow)


def test_half_sent_bodies_are_closed_and_others_are_still_answered(settings: Settings) -> None:
    """Hardening finding 3: a head had to arrive in 10 s, a body never; about 4,050 connections
    that sent half a body left 23 of 23 legitimate requests with 503."""
    tight = settings.model_copy(update={"request_body_timeout_s": 1.0, "max_connections": 60})
    token = add_user(tight, "tester")
    server = ServerThread(tight).start()
    try:
        halves = []
        for _ in range(50):  # a route that reads its body: it waits for the rest
            s = connect(server)
            s.sendall(
                b"POST /api/sessions HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                b"Authorization: Bearer " + token.encode() + b'\r\nContent-Length: 100\r\n\r\n{"name": '
            )
            halves.append(s)
        for s in halves:
            assert closed_by_server(s)  # its body's clock ran out
            s.close()
        for _ in range(20):  # the places they held are free again
            legit = connect(server)
            legit.sendall(b"GET /docs HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
            assert legit.recv(12).startswith(b"HTTP/1.1 200")
            legit.close()
    finally:
        server.stop()


def test_one_address_holds_at_most_its_share_of_the_connections(settings: Settings) -> None:
    """Finding 3 too: no client address may take every one of ``max_connections``."""
    server = ServerThread(settings.model_copy(update={"max_connections_per_address": 5})).start()
    try:
        held = [connect(server) for _ in range(5)]
        for s in held:  # each is served
            s.sendall(b"GET /docs HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            assert s.recv(12).startswith(b"HTTP/1.1 200")
        beyond = connect(server)
        assert beyond.recv(12) == b"HTTP/1.1 503"  # refused at once, before it sent anything
        assert closed_by_server(beyond)
        beyond.close()
        held.pop().close()  # one closed: its place is free once the server has seen it go
        deadline = time.monotonic() + 10
        while True:
            again = connect(server)
            again.sendall(b"GET /docs HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
            first = again.recv(12)
            again.close()
            if first.startswith(b"HTTP/1.1 200"):
                break
            assert first == b"HTTP/1.1 503" and time.monotonic() < deadline
            time.sleep(0.05)
        for s in held:
            s.close()
    finally:
        server.stop()


def test_a_413_ends_its_connection_so_the_next_request_is_not_read_from_its_body(
    live_server: ServerThread,
) -> None:
    """Finding 12: after a 413 the unread body was read as the next request's head (431)."""
    s = connect(live_server)
    big = 64 * 1024 + 1
    s.sendall(
        b"POST /api/sessions HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        b"Content-Length: " + str(big).encode() + b"\r\n\r\n" + b"{" * 1000
    )
    answer = b""
    while b"\r\n\r\n" not in answer:
        answer += s.recv(65536)
    head = answer.split(b"\r\n\r\n")[0].lower()
    assert head.startswith(b"http/1.1 413") and b"connection: close" in head
    assert closed_by_server(s)
    s.close()
    with httpx.Client(base_url=live_server.url, headers=bearer(live_server.token)) as http:  # type: ignore[attr-defined]
        assert http.post("/api/sessions", content=b"{" * big).status_code == 413
        assert http.get("/api/me").status_code == 200  # the next request is its own
