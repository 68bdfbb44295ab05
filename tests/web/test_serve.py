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
        wait_up(url, proc)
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


def serve_process(env: dict[str, str]) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-c", "from app.cli import entry; entry()", "serve"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def wait_up(url: str, proc: subprocess.Popen[bytes]) -> None:
    """Return once ``sparc serve`` at ``url`` answers; fail if it exits or takes a minute."""
    deadline = time.monotonic() + 60
    while True:
        try:
            httpx.get(f"{url}/api/sessions", timeout=1)
            return
        except httpx.HTTPError:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise AssertionError("sparc serve did not start") from None
            time.sleep(0.2)


def test_a_second_server_on_one_sqlite_file_without_leases_refuses_to_start(tmp_path: Path) -> None:
    db = tmp_path / "serve.db"
    env = {**os.environ, "SPARC_DATABASE_URL": f"sqlite:///{db}", "SPARC_FREEZE_HEAP": "false"}
    port = free_port()
    first = serve_process({**env, "SPARC_PORT": str(port)})
    try:
        wait_up(f"http://127.0.0.1:{port}", first)
        second = subprocess.run(
            [sys.executable, "-c", "from app.cli import entry; entry()", "serve"],
            env={**env, "SPARC_PORT": str(free_port())},
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert second.returncode == 2, second
        assert "another server already serves" in second.stderr + second.stdout
        assert "Traceback" not in second.stderr
        # A server with leases beside one without is refused too.
        leased = subprocess.run(
            [sys.executable, "-c", "from app.cli import entry; entry()", "serve"],
            env={**env, "SPARC_PORT": str(free_port()), "SPARC_LEASE_S": "5"},
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert leased.returncode == 2 and "without leases" in leased.stderr + leased.stdout, leased
        # A killed server leaves no claim behind: the next one starts.
        first.kill()
        first.wait(timeout=10)
        port = free_port()
        first = serve_process({**env, "SPARC_PORT": str(port)})
        wait_up(f"http://127.0.0.1:{port}", first)
    finally:
        if first.poll() is None:
            first.kill()
        first.wait(timeout=10)
