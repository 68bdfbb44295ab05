"""Settings: defaults, the SPARC_ prefix, and refusal of bad values."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from app.config import Settings


def test_defaults() -> None:
    s = Settings()
    assert (s.database_url, s.host, s.port, s.countdown_s) == (
        "sqlite:///./data/sparc.db",
        "127.0.0.1",
        8000,
        3.0,
    )


def test_environment_prefix(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SPARC_PORT", "9001")
    monkeypatch.setenv("SPARC_COUNTDOWN_S", "null")
    monkeypatch.setenv("SPARC_DATABASE_URL", "sqlite:///x.db")
    s = Settings()
    assert (s.port, s.countdown_s, s.database_url) == (9001, None, "sqlite:///x.db")


@pytest.mark.parametrize(
    "bad", [{"port": 0}, {"port": 70000}, {"countdown_s": 0.1}, {"countdown_s": 61}, {"database_url": " "}]
)
def test_bad_values_are_refused(bad: dict[str, object]) -> None:
    with pytest.raises(ValidationError):
        Settings(**bad)  # type: ignore[arg-type]
