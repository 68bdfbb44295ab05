"""Shared test fixtures. Layer-specific fixtures live in each tests/<layer>/conftest.py."""

from __future__ import annotations

import os

import torch

# Tiny models: one thread is fastest and keeps runs reproducible.
torch.set_num_threads(1)


def required(name: str) -> bool:
    """True when CI demands an optional dependency (REQUIRE_BROWSER=1, REQUIRE_POSTGRES=1)."""
    return os.environ.get(f"REQUIRE_{name.upper()}", "") not in ("", "0", "false")
