"""Checked API tokens kept a short while (``app/web/principals.py``): what is believed, and for how long."""

from __future__ import annotations

from collections.abc import Iterator
from datetime import UTC, datetime

import pytest

from app.accounts import AccountService
from app.config import Settings
from app.domain import Role
from app.live.clock import FakeClock
from app.main import create_app
from app.store import User
from app.web.principals import TokenCache
from tests.web.conftest import TestClient, add_user, bearer


class Ticks:
    """A monotonic clock moved by hand."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def user(name: str) -> User:
    return User(f"id-{name}", name, Role.TRAINEE, None, datetime(2026, 1, 1, tzinfo=UTC))


def test_a_kept_token_is_believed_until_its_time_runs_out() -> None:
    ticks = Ticks()
    cache = TokenCache(ttl_s=2.0, clock=ticks)
    assert cache.get("sparc_a") is None
    cache.put("sparc_a", user("ada"))
    assert cache.get("sparc_a") == user("ada") and cache.get("sparc_b") is None
    ticks.t += 1.9
    assert cache.get("sparc_a") == user("ada")
    ticks.t += 0.1
    assert cache.get("sparc_a") is None and len(cache) == 0


def test_the_cache_is_bounded_forgets_by_user_and_can_be_off() -> None:
    cache = TokenCache(max_tokens=3, clock=Ticks())
    for i in range(5):
        cache.put(f"sparc_{i}", user("ada" if i % 2 else "bob"))
    assert len(cache) == 3 and cache.get("sparc_0") is None and cache.get("sparc_4") is not None
    cache.forget("bob")
    assert [cache.get(f"sparc_{i}") is not None for i in (2, 3, 4)] == [False, True, False]
    cache.forget()
    assert len(cache) == 0
    off = TokenCache(ttl_s=0)
    off.put("sparc_a", user("ada"))
    assert off.get("sparc_a") is None and len(off) == 0


def test_keys_are_hashes_not_tokens() -> None:
    cache = TokenCache()
    cache.put("sparc_secret", user("ada"))
    assert cache.get("sparc_secret") == user("ada")
    assert all("sparc_secret" not in key for key in cache._users)


@pytest.fixture
def ticks() -> Ticks:
    return Ticks()


@pytest.fixture
def served(settings: Settings, clock: FakeClock, ticks: Ticks) -> Iterator[TestClient]:
    with TestClient(create_app(settings, clock=clock)) as c:
        c.app.state.services.tokens = TokenCache(clock=ticks)  # type: ignore[attr-defined]
        yield c


def accounts_of(client: TestClient) -> AccountService:
    accounts: AccountService = client.app.state.services.accounts  # type: ignore[attr-defined]
    return accounts


def test_a_revoked_token_is_refused_once_its_check_has_run_out(
    served: TestClient, settings: Settings, ticks: Ticks
) -> None:
    token = add_user(settings, "ada")
    body = {"learner": "random", "seed": 1, "countdown_s": None}
    sid = served.post("/api/sessions", json=body, headers=bearer(token)).json()["id"]
    assert served.get(f"/api/sessions/{sid}", headers=bearer(token)).status_code == 200
    (info,) = accounts_of(served).accounts.tokens()
    accounts_of(served).accounts.revoke_token(info.id)  # as `sparc tokens revoke` does, elsewhere
    ticks.t += 1.0  # still believed: the check is less than TOKEN_TTL_S old
    assert served.get(f"/api/sessions/{sid}", headers=bearer(token)).status_code == 200
    ticks.t += 1.0
    for path in (f"/api/sessions/{sid}", "/api/me"):
        r = served.get(path, headers=bearer(token))
        assert r.status_code == 401, (path, r.text)


def test_an_unknown_token_is_never_kept(served: TestClient, settings: Settings) -> None:
    add_user(settings, "ada")
    token, _ = accounts_of(served).create_token("ada")
    wrong = token[:-4] + ("aaaa" if not token.endswith("aaaa") else "bbbb")
    for _ in range(2):
        assert served.get("/api/me", headers=bearer(wrong)).status_code == 401
    assert served.get("/api/me", headers=bearer(token)).json()["username"] == "ada"  # at once


def test_a_kept_token_still_meets_roles_and_ownership(served: TestClient, settings: Settings) -> None:
    ada, bob = add_user(settings, "ada"), add_user(settings, "bob")
    rita = add_user(settings, "rita", "researcher")
    body = {"learner": "random", "seed": 1, "countdown_s": None}
    sid = served.post("/api/sessions", json=body, headers=bearer(ada)).json()["id"]
    decision = {"proposal_id": f"{sid}:0", "action": None}
    for _ in range(2):  # the second time, every token is a kept one and the session is in memory
        assert served.get(f"/api/sessions/{sid}", headers=bearer(bob)).status_code == 404
        r = served.post(f"/api/sessions/{sid}/decisions", json=decision, headers=bearer(bob))
        assert r.status_code == 404
        assert served.get(f"/api/sessions/{sid}", headers=bearer(rita)).status_code == 200
        r = served.post(f"/api/sessions/{sid}/decisions", json=decision, headers=bearer(rita))
        assert r.status_code == 403
        assert served.get("/api/users", headers=bearer(ada)).status_code == 403
    r = served.post(f"/api/sessions/{sid}/decisions", json=decision, headers=bearer(ada))
    assert r.status_code == 200 and r.json()["decided_by"] == "ada"
    assert len(served.app.state.services.tokens) == 3  # type: ignore[attr-defined]
