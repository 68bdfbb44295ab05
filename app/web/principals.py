"""Checked API tokens, kept in memory a short while: a script's decision skips the token's read.

A scripted supervisor sends the same bearer token with every request. Checking it is a SHA-256 and
an indexed read in a worker thread (``docs/security.md``), which was one of the two thread hops and
an eighth of the server's CPU per decision at load (``docs/lab/2026-12-scaling-history.md``,
section 2). A token found
valid is kept here for :data:`TOKEN_TTL_S` seconds; a request with a kept token is checked on the
event loop, without the read and without the hop.

- Only **valid** tokens are kept: an unknown or revoked one is read from the database every time,
  so a token created a moment ago works at once, and guessing costs what it did.
- **Revoking** a token or **removing** a user (``sparc tokens revoke``, ``sparc users remove``:
  another process, so nothing here hears of it) takes effect within :data:`TOKEN_TTL_S` seconds,
  not at the very next request. Roles never change (a user keeps the role they were added with).
- Keys are the tokens' SHA-256, as in the database: no token is kept in the clear.
- At most :data:`MAX_TOKENS` tokens; past that the oldest goes.

Browser cookies are not kept: a person's requests are few, and signing out must end a session at
once.
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections.abc import Callable

from app.store import User

#: How long a checked token is believed without reading the database again (seconds).
TOKEN_TTL_S = 2.0
#: How many checked tokens are kept at most.
MAX_TOKENS = 1024


def _key(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


class TokenCache:
    """Tokens found valid, with their user, each believed until ``ttl_s`` after its check."""

    def __init__(
        self,
        ttl_s: float = TOKEN_TTL_S,
        max_tokens: int = MAX_TOKENS,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.ttl_s = ttl_s
        self.max_tokens = max_tokens
        self._clock = clock
        self._lock = threading.Lock()
        self._users: dict[str, tuple[User, float]] = {}

    def get(self, token: str) -> User | None:
        """The token's user if it was found valid less than ``ttl_s`` ago, else ``None``."""
        if self.ttl_s <= 0:
            return None
        key = _key(token)
        with self._lock:
            kept = self._users.get(key)
            if kept is None:
                return None
            if kept[1] <= self._clock():
                del self._users[key]
                return None
            return kept[0]

    def put(self, token: str, user: User) -> None:
        """Keep a token just found valid."""
        if self.ttl_s <= 0:
            return
        key = _key(token)
        with self._lock:
            self._users.pop(key, None)
            while len(self._users) >= self.max_tokens:
                del self._users[next(iter(self._users))]  # the oldest check
            self._users[key] = (user, self._clock() + self.ttl_s)

    def forget(self, username: str | None = None) -> None:
        """Drop the kept tokens of ``username`` (``None``: all of them)."""
        with self._lock:
            if username is None:
                self._users.clear()
            else:
                self._users = {k: v for k, v in self._users.items() if v[0].username != username}

    def __len__(self) -> int:
        with self._lock:
            return len(self._users)
