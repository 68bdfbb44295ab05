"""Fixtures for the live layer: a real SQLite file, a fake clock, a manager."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from app.live.broker import Broker
from app.live.clock import Clock, FakeClock
from app.live.manager import LiveManager
from app.store import SessionSpec, Store, open_database


@pytest.fixture
def db_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'live.db'}"


@pytest.fixture
def make_store(db_url: str) -> Iterator[Callable[[], Store]]:
    """A fresh Store on the test's database file (call again to 'restart')."""
    dbs = []

    def make() -> Store:
        db = open_database(db_url)
        db.upgrade()
        dbs.append(db)
        return Store(db)

    yield make
    for db in dbs:
        db.dispose()


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def make_manager(make_store: Callable[[], Store], clock: FakeClock) -> Iterator[Callable[..., LiveManager]]:
    """A manager on a fresh store; stopped at the end of the test."""
    managers: list[LiveManager] = []

    def make(*, clock_: Clock | None = None, start: bool = False, **kwargs: object) -> LiveManager:
        manager = LiveManager(make_store(), Broker(), clock=clock_ or clock, **kwargs)  # type: ignore[arg-type]
        if start:
            manager.start()
        managers.append(manager)
        return manager

    yield make
    for manager in managers:
        manager.stop()


@pytest.fixture
def manager(make_manager: Callable[..., LiveManager]) -> LiveManager:
    return make_manager()


def spec(**overrides: object) -> SessionSpec:
    """A session spec for tests: the random learner (fast), a seed, a 3 s countdown."""
    values: dict[str, object] = {"name": "test", "profile": "high", "learner": "random", "seed": 7}
    values.update(overrides)
    return SessionSpec(**values)  # type: ignore[arg-type]
