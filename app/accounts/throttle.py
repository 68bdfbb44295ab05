"""Login throttling: a few failed attempts per name and address, more per address or per name, then a wait.

Three limits (:data:`LIMITS`), each on failures within a window:

- **per name and address** (5 in 5 min): one person mistyping, or one guesser trying one name;
- **per address** (30 in 5 min): one place trying many names (a classroom behind one address
  still has room for its people's slips);
- **per name** (50 in an hour), from anywhere: a slower rate that bounds the guesses against one
  name from many addresses, and is high enough that a few bad tries from elsewhere never lock the
  right person out: with the right password from an address of her own she gets in.

An attempt is **reserved** before its password is checked (:meth:`LoginThrottle.reserve`) and
counts as a failure until it succeeds: parallel guesses are counted as they arrive, not after
their (slow) argon2 checks, so at most the allowed ones are checked. A success takes its own
attempt back and forgets the failures of its name and address; it never clears the per-name
count, which an attacker's guesses from elsewhere made.

In memory, per process (the server is one process): a restart forgets the counts, which is fine
for slowing guessing down.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from app.store import AccountError


@dataclass(frozen=True, slots=True)
class Limit:
    """At most ``failures`` failed sign-ins within ``window_s`` seconds; then a wait until the
    oldest of them leaves the window."""

    failures: int
    window_s: float


#: The limits by what they count: ``"name+address"``, ``"address"``, ``"name"`` (see the module).
LIMITS: Mapping[str, Limit] = {
    "name+address": Limit(5, 300.0),
    "address": Limit(30, 300.0),
    "name": Limit(50, 3600.0),
}
#: Past this many keys, the ones with no failure left in their window are forgotten.
MAX_KEYS = 10_000


class Throttled(AccountError):
    """Too many failed sign-ins: wait ``retry_after_s`` seconds."""

    def __init__(self, retry_after_s: float, message: str = "too many failed sign-ins") -> None:
        self.retry_after_s = max(1, math.ceil(retry_after_s))  # whole seconds, never too soon
        super().__init__(f"{message}: try again in {self.retry_after_s} s")


class Attempt:
    """A sign-in attempt counted before its check; settle it with one of the three methods."""

    def __init__(self, throttle: LoginThrottle, keys: tuple[tuple[str, str], ...], at: float) -> None:
        self._throttle, self._keys, self._at = throttle, keys, at

    def failed(self) -> None:
        """The password was wrong: the attempt stays counted."""

    def succeeded(self) -> None:
        """The password was right: the attempt is taken back, the name-and-address failures forgotten."""
        self._throttle._take_back(self._keys, self._at, forget=self._keys[0])

    def cancelled(self) -> None:
        """The password was never checked (the server was busy): the attempt is taken back."""
        self._throttle._take_back(self._keys, self._at, forget=None)


class LoginThrottle:
    """Counts sign-in attempts by name and address (:data:`LIMITS`); thread-safe."""

    def __init__(self, now: Callable[[], float], *, limits: Mapping[str, Limit] = LIMITS) -> None:
        self._now = now
        self.limits = dict(limits)
        self._times: dict[tuple[str, str], deque[float]] = {}
        self._lock = threading.Lock()

    def reserve(self, name: str, address: str) -> Attempt:
        """Count an attempt of ``name`` from ``address`` before it is checked; :class:`Throttled`
        (nothing counted) when any of its limits is reached."""
        keys = (("name+address", f"{name}\n{address}"), ("address", address), ("name", name))
        now = self._now()
        with self._lock:
            wait = 0.0
            for key in keys:
                limit = self.limits[key[0]]
                times = self._recent(key, now)
                if len(times) >= limit.failures:
                    wait = max(wait, times[0] + limit.window_s - now)
            if wait > 0:
                raise Throttled(wait)
            for key in keys:
                self._times.setdefault(key, deque()).append(now)
            if len(self._times) > MAX_KEYS:  # bound the memory an attacker can make us use
                for key in list(self._times):
                    if not self._recent(key, now):
                        del self._times[key]
        return Attempt(self, keys, now)

    def _take_back(
        self, keys: tuple[tuple[str, str], ...], at: float, forget: tuple[str, str] | None
    ) -> None:
        with self._lock:
            for key in keys:
                times = self._times.get(key)
                if times is not None and at in times:
                    times.remove(at)
            if forget is not None:
                self._times.pop(forget, None)

    def _recent(self, key: tuple[str, str], now: float) -> deque[float]:
        times = self._times.get(key)
        if times is None:
            return deque()
        window = self.limits[key[0]].window_s
        while times and times[0] <= now - window:
            times.popleft()
        return times
