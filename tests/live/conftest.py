"""Fixtures for the live layer: a real SQLite file, a fake clock, a live."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from app.domain import SessionSpec
from app.live.broker import Broker
from app.live.clock import Clock, FakeClock
from app.live.service import LiveService
from app.store import Store, open_database


@pytest.fixture
def db_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'live.db'}"


@pytest.fixture
def make_store(db_url: str) -> Iterator[Callable[[], Store]]:
    """A fresh Store on the test's database file (call again to 'restart')."""
    stores = []

    def make() -> Store:
        db = open_database(db_url)
        db.upgrade()
        stores.append(Store(db))
        return stores[-1]

    yield make
    for store in stores:
        store.close()


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def make_live(make_store: Callable[[], Store], clock: FakeClock) -> Iterator[Callable[..., LiveService]]:
    """A live service on a fresh store; stopped at the end of the test."""
    services: list[LiveService] = []

    def make(
        *,
        clock_: Clock | None = None,
        start: bool = False,
        store: Store | None = None,
        broker: Broker | None = None,
        **kwargs: object,
    ) -> LiveService:
        """``store``/``broker``: the ones a test's policies were built with (else fresh ones)."""
        store, broker = store or make_store(), broker or Broker()
        live = LiveService(store, broker, clock=clock_ or clock, **kwargs)  # type: ignore[arg-type]
        if start:
            live.start()
        services.append(live)
        return live

    yield make
    for live in services:
        live.stop()


@pytest.fixture
def live(make_live: Callable[..., LiveService]) -> LiveService:
    return make_live()


def spec(**overrides: object) -> SessionSpec:
    """A session spec for tests: the random learner (fast), a seed, a 3 s countdown."""
    values: dict[str, object] = {"name": "test", "profile": "high", "learner": "random", "seed": 7}
    values.update(overrides)
    return SessionSpec(**values)  # type: ignore[arg-type]
