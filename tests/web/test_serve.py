"""``sparc serve``: migrations, then uvicorn; bad settings are one line; shutdown is quick."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from app.cli import main
from app.server import free_port


def test_bad_port_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["serve", "--port", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: bad setting port") and "\n" not in err


@pytest.mark.slow
def test_serve_applies_migrations_and_ends_open_streams_itself_when_it_stops(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    port = free_port()
    db = tmp_path / "serve.db"
    # A graceful-shutdown bound far beyond the wait below: the server stops in time only if it
    # ends the open stream itself, not by waiting it out.
    env = {
        **os.environ,
        "SPARC_PORT": str(port),
        "SPARC_DATABASE_URL": f"sqlite:///{db}",
        "SPARC_GRACEFUL_SHUTDOWN_S": "60",
    }
    # The contract for scripts: a user and a token from the command line (which migrates first).
    assert main(["users", "add", "script", "--role", "trainee", "--db", f"sqlite:///{db}"]) == 0
    assert main(["tokens", "create", "script", "--db", f"sqlite:///{db}"]) == 0
    token = capsys.readouterr().out.strip().splitlines()[-1]
    auth = {"Authorization": f"Bearer {token}"}
    proc = subprocess.Popen(
        [sys.executable, "-c", "from app.cli import entry; entry()", "serve"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 30
        while True:
            try:
                httpx.get(f"{url}/api/sessions", timeout=1)
                break
            except httpx.HTTPError:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise AssertionError("sparc serve did not start") from None
                time.sleep(0.2)
        sid = httpx.post(f"{url}/api/sessions", json={"learner": "random"}, headers=auth).json()["id"]
        with (
            httpx.Client(timeout=None, headers=auth) as http,
            http.stream("GET", f"{url}/api/sessions/{sid}/events") as r,
        ):
            lines = r.iter_lines()
            next(lines)  # the stream is open
            proc.send_signal(signal.SIGINT)
            rest = list(lines)  # returns when the server has closed the stream
            returncode = proc.wait(timeout=30)  # a bound, not a measurement: 60 s would fail it
        assert not any(line.startswith("event: error") for line in rest), rest[-5:]
        assert returncode in (0, 128 + signal.SIGINT), returncode  # uvicorn re-raises the signal
        assert proc.stdout is not None
        log = proc.stdout.read().decode()
        assert "Traceback" not in log and "Cancel" not in log, log[-2000:]
        # The learners were loaded before the sockets opened, and the startup heap frozen: the
        # imports alone are well over 100,000 objects (a full collection then skips them).
        frozen = re.search(
            r"(\d+) objects of the startup heap moved out of the garbage collector's sight", log
        )
        assert frozen is not None and int(frozen.group(1)) > 100_000, log[-2000:]
        assert db.exists()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()


def test_freeze_heap_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    from app.config import Settings

    assert Settings().freeze_heap is True
    monkeypatch.setenv("SPARC_FREEZE_HEAP", "false")
    assert Settings().freeze_heap is False


def test_access_log_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    from app.config import Settings

    assert Settings().access_log is False
    monkeypatch.setenv("SPARC_ACCESS_LOG", "1")
    assert Settings().access_log is True
