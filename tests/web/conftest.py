"""Fixtures for the web layer: the app on a temporary SQLite file, a fake clock, a real server."""

from __future__ import annotations

import socket
import threading
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import uvicorn
from starlette.exceptions import StarletteDeprecationWarning

from app.config import Settings
from app.live.clock import FakeClock
from app.main import create_app

with warnings.catch_warnings():
    # Starlette asks for httpx2 instead of httpx; the TestClient works the same with either.
    warnings.simplefilter("ignore", StarletteDeprecationWarning)
    from fastapi.testclient import TestClient


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    return Settings(database_url=f"sqlite:///{tmp_path / 'web.db'}", graceful_shutdown_s=1.0)


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def client(settings: Settings, clock: FakeClock) -> Iterator[TestClient]:
    """The app with its lifespan running, on a fake clock."""
    with TestClient(create_app(settings, clock=clock)) as c:
        yield c


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LiveServer:
    """The app under a real uvicorn server in a thread (TestClient opens no socket)."""

    def __init__(self, settings: Settings, **app_kwargs: Any) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        config = uvicorn.Config(
            create_app(settings, **app_kwargs),
            host="127.0.0.1",
            port=self.port,
            log_level="warning",
            timeout_graceful_shutdown=int(settings.graceful_shutdown_s) or 1,
            lifespan="on",
        )
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, name="uvicorn-test", daemon=True)

    def start(self) -> LiveServer:
        self.thread.start()
        deadline = time.monotonic() + 20
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the test server did not start")
            time.sleep(0.02)
        return self

    def stop(self) -> float:
        """Stop the server; returns how long shutdown took (s)."""
        t0 = time.monotonic()
        self.server.should_exit = True
        self.thread.join(timeout=30)
        return time.monotonic() - t0


@pytest.fixture
def live_server(settings: Settings) -> Iterator[LiveServer]:
    """A real server on a free port, wall clock."""
    server = LiveServer(settings).start()
    yield server
    server.stop()
