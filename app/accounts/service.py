"""The accounts' rules: who may sign in, with what, for how long; the first run's sign-in link.

Plain Python over the store (no web framework), called by the web layer and the CLI. Every check
that runs on a request is a SHA-256 and one indexed read; argon2 runs only when a password is set
or tried, and from the web only on the bounded password workers (:mod:`app.accounts.work`), after
the attempt was counted by the throttle (:mod:`app.accounts.throttle`).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from app.accounts.hashing import (
    check_password,
    digest,
    hash_password,
    new_secret,
    new_token,
    verify_password,
)
from app.accounts.throttle import Attempt, LoginThrottle
from app.accounts.work import Busy, PasswordWork
from app.domain import Role
from app.store import AccountError, Store, TokenInfo, User, WebSession

USERNAME = re.compile(r"[a-z0-9][a-z0-9._-]{0,63}")
LABEL_MAX = 200
FIRST_ADMIN = "admin"


class BadCredentials(AccountError):
    """A sign-in that did not match (the message never says which part was wrong)."""


@dataclass(frozen=True, slots=True)
class SignIn:
    """A new browser session: the cookie's value (shown once) and what it stands for."""

    cookie: str
    session: WebSession


def check_username(username: str) -> str:
    """The username, lower-case, if acceptable; ``AccountError`` says why not."""
    name = username.strip().lower()
    if not USERNAME.fullmatch(name):
        raise AccountError(
            f"a username is 1 to 64 characters: lower-case letters, digits, '.', '_' or '-', starting "
            f"with a letter or digit; got {username!r}"
        )
    return name


class AccountService:
    """Users, tokens and browser sessions of one store."""

    def __init__(
        self,
        store: Store,
        *,
        now: Callable[[], float],
        session_ttl_s: float = 12 * 3600,
        link_ttl_s: float = 900,
        throttle: LoginThrottle | None = None,
        work: PasswordWork | None = None,
    ) -> None:
        self.store = store
        self.accounts = store.accounts
        self._now = now
        self.session_ttl = timedelta(seconds=session_ttl_s)
        self.link_ttl = timedelta(seconds=link_ttl_s)
        self.throttle = throttle or LoginThrottle(now)
        self.work = work or PasswordWork()
        """Where sign-ins and password changes hash: a few at once (``docs/security.md``)."""

    def close(self) -> None:
        """Finish the password work under way and stop its threads."""
        self.work.close()

    def now(self) -> datetime:
        """The service's clock, as an aware UTC datetime."""
        return datetime.fromtimestamp(self._now(), UTC)

    # -- users and tokens (the CLI) -------------------------------------------------------------

    def add_user(self, username: str, role: Role | str, password: str | None = None) -> User:
        """A new user; with no password it can use tokens only (a script's account)."""
        name = check_username(username)
        try:
            wanted = Role.parse(role)
            hashed = None if password is None else hash_password(check_password(password))
        except ValueError as exc:
            raise AccountError(str(exc)) from None
        return self.accounts.add_user(name, wanted, hashed)

    def set_password(self, username: str, password: str) -> None:
        """Set (or replace) a user's password, as an admin does (``sparc users password``): no
        current password asked; their browsers are signed out."""
        try:
            hashed = hash_password(check_password(password))
        except ValueError as exc:
            raise AccountError(str(exc)) from None
        self.accounts.set_password(check_username(username), hashed)

    def create_token(self, username: str, label: str | None = None) -> tuple[str, TokenInfo]:
        """A new API token for the user: the token (shown once, never stored) and its record."""
        if label is not None and (not label.strip() or len(label) > LABEL_MAX):
            raise AccountError(f"a token's label is 1 to {LABEL_MAX} characters")
        token, token_id = new_token()
        info = self.accounts.add_token(check_username(username), token_id, digest(token), label)
        return token, info

    def user_for_token(self, token: str) -> User | None:
        """The user a bearer token acts as (``None``: unknown or revoked)."""
        if not token or len(token) > 200:
            return None
        return self.accounts.user_by_token(digest(token))

    # -- browsers -----------------------------------------------------------------------------------

    def sign_in(self, username: str, password: str, *, client: str) -> SignIn:
        """A browser session for a matching name and password (waits for :meth:`begin_sign_in`)."""
        return self.begin_sign_in(username, password, client=client).result()

    def begin_sign_in(self, username: str, password: str, *, client: str) -> Future[SignIn]:
        """Start a sign-in of ``username`` from the address ``client``, without blocking.

        The attempt is counted at once (:class:`Throttled` past a limit) and the password checked
        on the password workers (:class:`~app.accounts.work.Busy` when they are full: nothing is
        counted then). The future holds the browser session, or raises :class:`BadCredentials`.
        """
        name = username.strip().lower()[:64]
        attempt = self.throttle.reserve(name, client)
        return self._submit(attempt, self._check_sign_in, name, password[:1024], attempt)

    def _check_sign_in(self, name: str, password: str, attempt: Attempt) -> SignIn:
        try:
            user = self.accounts.user(name) if USERNAME.fullmatch(name) else None
            right = verify_password(password, None if user is None else user.password_hash)
        except BaseException:  # the database failed: the password was never checked
            attempt.cancelled()
            raise
        if not right:
            attempt.failed()
            raise BadCredentials("wrong username or password")
        assert user is not None
        attempt.succeeded()
        return self._start(user)

    def begin_password_change(
        self, username: str, current: str | None, new: str, *, client: str
    ) -> Future[SignIn]:
        """Start changing one's own password, without blocking: ``current`` must be the password
        the user has (``None`` only when they have none yet: the first run's admin).

        Counted and bounded as a sign-in (:meth:`begin_sign_in`): a stolen browser session cannot
        guess the current password faster than a sign-in could. The future holds a new browser
        session (every other one of the user's is signed out), or raises :class:`BadCredentials`
        (a wrong current password) or :class:`~app.store.AccountError` (a missing one).
        """
        try:
            new = check_password(new)
        except ValueError as exc:
            raise AccountError(str(exc)) from None
        name = check_username(username)
        attempt = self.throttle.reserve(name, client)
        return self._submit(attempt, self._change_password, name, current, new, attempt)

    def _change_password(self, name: str, current: str | None, new: str, attempt: Attempt) -> SignIn:
        try:
            user = self.accounts.user(name)
        except BaseException:
            attempt.cancelled()
            raise
        if user is None:
            attempt.cancelled()
            raise BadCredentials("no such user")
        if user.password_hash is not None:
            if not current:
                attempt.cancelled()
                raise AccountError("your current password is needed to set a new one")
            if not verify_password(current[:1024], user.password_hash):
                attempt.failed()
                raise BadCredentials("the current password is wrong")
        attempt.succeeded()
        self.accounts.set_password(name, hash_password(new))
        return self._start(user)

    def _submit(self, attempt: Attempt, job: Callable[..., SignIn], *args: object) -> Future[SignIn]:
        try:
            return self.work.submit(job, *args)
        except Busy:
            attempt.cancelled()
            raise

    def web_session(self, cookie: str | None) -> WebSession | None:
        """The signed-in browser a cookie stands for, if it is still valid."""
        if not cookie or len(cookie) > 200:
            return None
        return self.accounts.web_session(digest(cookie), self.now())

    def sign_out(self, cookie: str | None) -> None:
        """End the browser session (idempotent)."""
        if cookie:
            self.accounts.end_web_session(digest(cookie))

    def _start(self, user: User) -> SignIn:
        cookie, csrf = new_secret(), new_secret()
        now = self.now()
        expires = now + self.session_ttl
        self.accounts.start_web_session(user.id, digest(cookie), csrf, expires, now)
        return SignIn(cookie, WebSession(user, csrf, expires))

    # -- the first run -------------------------------------------------------------------------

    def first_run_link(self) -> str | None:
        """On a database where nobody can sign in as admin: the secret of a one-time link, else ``None``.

        With no users at all, the ``admin`` account is created first (without a password). The
        link signs in once, within ``link_ttl``; then the admin sets a password.
        """
        users = self.accounts.users()
        admins = [u for u in users if u.role is Role.ADMIN]
        if any(a.password_hash is not None for a in admins):
            return None
        if admins:
            admin = admins[0]
        elif users:
            return None  # people were added from the CLI without an admin: nothing to offer
        else:
            admin = self.accounts.add_user(FIRST_ADMIN, Role.ADMIN, None)
        secret = new_secret()
        self.accounts.add_sign_in_link(admin.id, digest(secret), self.now() + self.link_ttl)
        return secret

    def use_link(self, secret: str | None) -> SignIn | None:
        """Sign in with a one-time link (spent now); ``None`` when unknown, used or expired."""
        if not secret or len(secret) > 200:
            return None
        user = self.accounts.use_sign_in_link(digest(secret), self.now())
        return None if user is None else self._start(user)
