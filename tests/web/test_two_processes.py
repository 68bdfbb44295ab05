"""Two server processes on one database (PostgreSQL, or one SQLite file whose writers take turns):
each live session is driven by exactly one of them, and the sessions of one killed with SIGKILL are
taken over by the other with no acknowledged decision lost (issue 15, ``docs/scaling.md``)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

import httpx
import pytest

from app.config import Settings
from app.store import Store, open_database
from tests.web.conftest import add_user, bearer
from tests.web.test_serve import free_port, wait_up

LEASE_S = 2.0
ACTIONS = ("encouragement", "waving", "proposition")


@contextmanager
def server(database_url: str, name: str) -> Iterator[tuple[str, subprocess.Popen[bytes]]]:
    """``sparc serve`` on a free port with leases on; its URL and process, stopped at the end."""
    port = free_port()
    env = {
        **os.environ,
        "SPARC_PORT": str(port),
        "SPARC_DATABASE_URL": database_url,
        "SPARC_LEASE_S": str(LEASE_S),
        "SPARC_SERVER_ID": name,
        "SPARC_COUNTDOWN_S": "null",
    }
    proc = subprocess.Popen(
        [sys.executable, "-c", "from app.cli import entry; entry()", "serve"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_up(url, proc)
        yield url, proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)  # a graceful stop (releases the leases)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)


def decide(http: httpx.Client, url: str, sid: str, proposal: dict, i: int) -> httpx.Response:
    # Overrides now and then, so the learners' surprise updates run too.
    action = ACTIONS[(ACTIONS.index(proposal["action"]) + 1) % 3] if i % 3 == 0 else None
    body = {"proposal_id": proposal["proposal_id"], "action": action}
    return http.post(f"{url}/api/sessions/{sid}/decisions", json=body)


@pytest.mark.slow
def test_sessions_of_a_killed_process_are_taken_over_with_no_acknowledged_decision_lost(
    database_url: str,
) -> None:
    token = add_user(Settings(database_url=database_url), "script", role="trainee")
    with (
        httpx.Client(headers=bearer(token), timeout=30) as http,
        server(database_url, "a") as (url_a, proc_a),
        server(database_url, "b") as (url_b, _proc_b),
    ):
        sessions = {}  # session id -> (its server's url, its pending proposal, acknowledged steps)
        for url in (url_a, url_a, url_a, url_b):
            r = http.post(f"{url}/api/sessions", json={"learner": "sparc", "seed": len(sessions)})
            assert r.status_code == 201, r.text
            sid = r.json()["id"]
            sessions[sid] = [url, http.get(f"{url}/api/sessions/{sid}/proposal").json(), 0]
        for i in range(6):
            for sid, entry in sessions.items():
                r = decide(http, entry[0], sid, entry[1], i)
                assert r.status_code == 200, r.text
                entry[1], entry[2] = r.json()["next_proposal"], entry[2] + 1
        a_sessions = [sid for sid, e in sessions.items() if e[0] == url_a]
        # Exactly one process drives a session: the other refuses, in words, and changes nothing.
        refused = decide(http, url_b, a_sessions[0], sessions[a_sessions[0]][1], 1)
        assert refused.status_code == 409 and "driven by server process a" in refused.text

        proc_a.send_signal(signal.SIGKILL)
        proc_a.wait(timeout=10)
        for sid in a_sessions:
            entry = sessions[sid]
            deadline = time.monotonic() + 60  # a bound, not a measurement: the lease runs out first
            while (r := decide(http, url_b, sid, entry[1], 1)).status_code == 409:
                assert time.monotonic() < deadline, r.text
                time.sleep(0.2)
            assert r.status_code == 200, r.text
            # Taken over where a left it: the proposal a showed is the one b decided.
            assert r.json()["step"] == entry[2] == 6
            entry[0], entry[1], entry[2] = url_b, r.json()["next_proposal"], entry[2] + 1
        for i in range(3):
            for sid, entry in sessions.items():
                r = decide(http, entry[0], sid, entry[1], i)
                assert r.status_code == 200, r.text
                entry[1], entry[2] = r.json()["next_proposal"], entry[2] + 1

    store = Store(open_database(database_url))
    try:
        for sid, entry in sessions.items():
            steps = [s.step for s in store.steps(sid)]
            assert steps == list(range(entry[2]))  # every acknowledged decision, once, in order
            assert store.leases.holder(sid) is None  # b released its leases when it stopped
    finally:
        store.close()
