"""Accounts: users and roles, passwords (argon2), tokens (SHA-256), browser sessions, the first-run link.

On both backends (``store`` runs on a SQLite file and on PostgreSQL), with a clock moved by hand.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from app.accounts import AccountService, BadCredentials
from app.accounts.hashing import digest
from app.domain import Role
from app.live.clock import FakeClock
from app.store import AccountError, Store

PASSWORD = "correct horse battery"


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def accounts(store: Store, clock: FakeClock) -> Iterator[AccountService]:
    service = AccountService(store, now=clock.now, session_ttl_s=3600, link_ttl_s=600)
    yield service
    service.close()


def test_a_user_signs_in_with_the_password_and_nothing_else(accounts: AccountService) -> None:
    user = accounts.add_user("Ada", "trainee", PASSWORD)
    assert (user.username, user.role) == ("ada", Role.TRAINEE)
    assert user.password_hash is not None and user.password_hash.startswith("$argon2id$")
    assert PASSWORD not in user.password_hash
    signed = accounts.sign_in("ada", PASSWORD, client="1.2.3.4")
    session = accounts.web_session(signed.cookie)
    assert session is not None and session.user.username == "ada" and session.csrf_token
    for name, password in (("ada", "wrong password"), ("bob", PASSWORD), ("", ""), ("ada", PASSWORD + " ")):
        with pytest.raises(BadCredentials, match="wrong username or password"):
            accounts.sign_in(name, password, client=f"9.9.9.{len(password)}")


def test_the_database_keeps_only_hashes(accounts: AccountService, store: Store) -> None:
    accounts.add_user("ada", "trainee", PASSWORD)
    token, info = accounts.create_token("ada", "laptop")
    signed = accounts.sign_in("ada", PASSWORD, client="c")
    with store.db.engine.connect() as conn:
        dump = " ".join(
            str(row)
            for table in ("users", "api_tokens", "web_sessions")
            for row in conn.exec_driver_sql(f"SELECT * FROM {table}").fetchall()
        )
    assert token not in dump and signed.cookie not in dump and PASSWORD not in dump
    assert digest(token) in dump and digest(signed.cookie) in dump
    assert token.startswith("sparc_") and len(token) > 40 and info.label == "laptop"


def test_tokens_act_as_their_user_until_revoked(accounts: AccountService, store: Store) -> None:
    accounts.add_user("script", "researcher")  # no password: tokens only
    token, info = accounts.create_token("script")
    user = accounts.user_for_token(token)
    assert user is not None and (user.username, user.role) == ("script", Role.RESEARCHER)
    assert accounts.user_for_token(token + "x") is None and accounts.user_for_token("") is None
    with pytest.raises(BadCredentials):
        accounts.sign_in("script", "", client="c")  # no password: no browser sign-in
    store.accounts.revoke_token(info.id)
    assert accounts.user_for_token(token) is None
    assert store.accounts.revoke_token(info.id).revoked_at is not None  # idempotent
    with pytest.raises(AccountError, match="no token with id"):
        store.accounts.revoke_token("nope")


def test_browser_sessions_expire_and_sign_out(accounts: AccountService, clock: FakeClock) -> None:
    accounts.add_user("ada", "trainee", PASSWORD)
    first = accounts.sign_in("ada", PASSWORD, client="c")
    second = accounts.sign_in("ada", PASSWORD, client="c")
    accounts.sign_out(first.cookie)
    assert accounts.web_session(first.cookie) is None
    assert accounts.web_session(second.cookie) is not None  # another browser stays signed in
    clock.advance(3601)
    assert accounts.web_session(second.cookie) is None  # expired


def test_a_new_password_signs_every_browser_out(accounts: AccountService) -> None:
    accounts.add_user("ada", "trainee", PASSWORD)
    signed = accounts.sign_in("ada", PASSWORD, client="c")
    accounts.set_password("ada", "another good password")
    assert accounts.web_session(signed.cookie) is None
    with pytest.raises(BadCredentials):
        accounts.sign_in("ada", PASSWORD, client="c")
    assert accounts.sign_in("ada", "another good password", client="c").cookie


def test_removed_users_lose_everything_but_their_name(accounts: AccountService, store: Store) -> None:
    accounts.add_user("boss", "admin", PASSWORD)
    accounts.add_user("ada", "trainee", PASSWORD)
    token, _ = accounts.create_token("ada")
    signed = accounts.sign_in("ada", PASSWORD, client="c")
    store.accounts.remove_user("ada")
    assert accounts.user_for_token(token) is None and accounts.web_session(signed.cookie) is None
    assert [u.username for u in store.accounts.users()] == ["boss"]
    with pytest.raises(AccountError, match="never reused"):
        accounts.add_user("ada", "trainee")
    with pytest.raises(AccountError, match="last admin"):
        store.accounts.remove_user("boss")
    with pytest.raises(AccountError, match="no user named"):
        store.accounts.remove_user("ada")


@pytest.mark.parametrize(
    ("username", "role", "password", "message"),
    [
        ("", "trainee", None, "a username is"),
        ("ada lovelace", "trainee", None, "a username is"),
        ("../etc", "trainee", None, "a username is"),
        ("x" * 65, "trainee", None, "a username is"),
        ("ada", "boss", None, "unknown role 'boss'"),
        ("ada", "trainee", "short", "at least 8"),
        ("ada", "trainee", " padded password ", "spaces"),
    ],
)
def test_bad_users_are_refused_and_change_nothing(
    accounts: AccountService, store: Store, username: str, role: str, password: str | None, message: str
) -> None:
    with pytest.raises(AccountError, match=message):
        accounts.add_user(username, role, password)
    assert store.accounts.users() == []


def test_first_run_makes_the_admin_and_a_link_that_works_once(
    accounts: AccountService, store: Store, clock: FakeClock
) -> None:
    secret = accounts.first_run_link()
    assert secret is not None
    (admin,) = store.accounts.users()
    assert (admin.username, admin.role, admin.password_hash) == ("admin", Role.ADMIN, None)
    assert accounts.use_link("not the link") is None
    signed = accounts.use_link(secret)
    assert signed is not None and signed.session.user.username == "admin"
    assert accounts.use_link(secret) is None  # once
    again = accounts.first_run_link()  # still no password: a fresh link on the next start
    assert again is not None and again != secret
    clock.advance(601)
    assert accounts.use_link(again) is None  # expired
    accounts.set_password("admin", PASSWORD)
    assert accounts.first_run_link() is None  # the admin can sign in now: no more links


def test_no_link_when_people_exist_without_an_admin(accounts: AccountService) -> None:
    accounts.add_user("ada", "trainee", PASSWORD)
    assert accounts.first_run_link() is None
