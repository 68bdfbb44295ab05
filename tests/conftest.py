"""Shared test fixtures. Layer-specific fixtures live in each tests/<layer>/conftest.py."""

from __future__ import annotations

import os

import pytest

from app.learner import configure_torch

# The database fixtures (a SQLite file and a PostgreSQL schema per test) serve several folders.
pytest_plugins = ["tests.databases"]


def pytest_configure(config: pytest.Config) -> None:
    # Tiny models: one thread is fastest and keeps runs reproducible.
    configure_torch()


def required(name: str) -> bool:
    """True when CI demands an optional dependency (REQUIRE_BROWSER, REQUIRE_POSTGRES, REQUIRE_CADDY=1)."""
    return os.environ.get(f"REQUIRE_{name.upper()}", "") not in ("", "0", "false")
