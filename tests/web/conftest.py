"""Fixtures for the web layer: the app on a temporary SQLite file, a fake clock, a real server.

Every API call needs credentials now: ``client`` sends a trainee's bearer token, ``live_server``
has a trainee with a password (for the browser) and sets ``SPARC_TOKEN`` to their token (for
``SupervisorClient``). ``add_user`` makes more people for the security tests.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest
from starlette.exceptions import StarletteDeprecationWarning

from app.accounts import AccountService
from app.config import Settings
from app.live.clock import FakeClock
from app.main import create_app
from app.server import ServerThread
from app.store import Store, open_database

with warnings.catch_warnings():
    # Starlette asks for httpx2 instead of httpx; the TestClient works the same with either.
    warnings.simplefilter("ignore", StarletteDeprecationWarning)
    from fastapi.testclient import TestClient

PASSWORD = "a long enough password"
TESTER = "tester"


def add_user(settings: Settings, username: str, role: str = "trainee", password: str | None = None) -> str:
    """Add a user to the settings' database (migrating it first); returns a new token of theirs."""
    db = open_database(settings.database_url)
    db.upgrade()
    store = Store(db)
    try:
        accounts = AccountService(store, now=time.time)
        accounts.add_user(username, role, password)
        token, _info = accounts.create_token(username, "tests")
    finally:
        store.close()
    return token


def bearer(token: str) -> dict[str, str]:
    """The header that authenticates as a token."""
    return {"Authorization": f"Bearer {token}"}


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    return Settings(
        database_url=f"sqlite:///{tmp_path / 'web.db'}",
        graceful_shutdown_s=1.0,
        allowed_hosts=("127.0.0.1", "localhost", "testserver"),
        models_dir=str(tmp_path / "models"),
    )


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def token(settings: Settings) -> str:
    """A trainee's bearer token (the user ``tester``)."""
    return add_user(settings, TESTER, "trainee")


@pytest.fixture
def client(settings: Settings, clock: FakeClock, token: str) -> Iterator[TestClient]:
    """The app with its lifespan running, on a fake clock, signed in as the trainee ``tester``."""
    with TestClient(create_app(settings, clock=clock), headers=bearer(token)) as c:
        yield c


@pytest.fixture
def anonymous(settings: Settings, clock: FakeClock, token: str) -> Iterator[TestClient]:
    """The same app with no credentials (``token`` makes sure a user exists: no first-run link)."""
    with TestClient(create_app(settings, clock=clock)) as c:
        yield c


@pytest.fixture
def live_server(settings: Settings, monkeypatch: pytest.MonkeyPatch) -> Iterator[ServerThread]:
    """A real uvicorn server on a free port in a thread (TestClient opens no socket), wall clock.

    Its user ``tester`` (a trainee, password :data:`PASSWORD`) has a token in ``SPARC_TOKEN``.
    """
    token = add_user(settings, TESTER, "trainee", PASSWORD)
    monkeypatch.setenv("SPARC_TOKEN", token)
    server = ServerThread(settings).start()
    server.token = token  # type: ignore[attr-defined]
    yield server
    server.stop()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Iterator[None]:
    """A failed browser test's report says what its page said: notice, connection, errors."""
    outcome = yield
    report = outcome.get_result()  # type: ignore[attr-defined]
    page = getattr(item, "funcargs", {}).get("page")
    if report.when == "call" and report.failed and page is not None:
        from tests.web.browsing import journal

        report.sections.append(("what the page said", journal(page)))


def run_due_time_outs(client: TestClient) -> None:
    """What the deadline timer does after a fake clock moved, done now in the test's thread (the
    timer hands it to a live worker, whose turn the test cannot know; whichever runs a time-out
    first runs it, the other finds nothing due)."""
    client.app.state.services.live.expire_due()  # type: ignore[attr-defined]
