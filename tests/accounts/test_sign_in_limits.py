"""Sign-in limits: attempts counted before their check, per name and address, per address and per
name; password work bounded; changing a password needs the current one.

Issue 31's findings 1, 2, 6 and 7 through the service, on both backends with a clock moved by hand;
``tests/web/test_hardening_sign_in.py`` sends the same over HTTP to a real server.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Iterator

import pytest

from app.accounts import AccountService, BadCredentials, Busy, Limit, LoginThrottle, PasswordWork, Throttled
from app.accounts.throttle import LIMITS
from app.live.clock import FakeClock
from app.store import AccountError, Store

PASSWORD = "correct horse battery"
NEW = "a new good password"


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


def service(store: Store, clock: FakeClock, **kwargs: object) -> AccountService:
    accounts = AccountService(store, now=clock.now, **kwargs)  # type: ignore[arg-type]
    accounts.add_user("ada", "trainee", PASSWORD)
    return accounts


@pytest.fixture
def accounts(store: Store, clock: FakeClock) -> Iterator[AccountService]:
    accounts = service(store, clock)
    yield accounts
    accounts.close()


def test_a_few_bad_tries_from_elsewhere_never_lock_the_right_person_out(accounts: AccountService) -> None:
    """Finding 6: five bad tries for ada from five addresses, then her password from a sixth was 429."""
    for i in range(5):
        with pytest.raises(BadCredentials):
            accounts.sign_in("ada", f"guess number {i}", client=f"10.0.0.{i}")
    assert accounts.sign_in("ada", PASSWORD, client="10.0.1.1").cookie


def test_one_address_has_a_few_tries_at_a_name(accounts: AccountService, clock: FakeClock) -> None:
    limit = LIMITS["name+address"]
    for i in range(limit.failures):
        with pytest.raises(BadCredentials):
            accounts.sign_in("ada", f"guess number {i}", client="10.0.0.1")
    with pytest.raises(Throttled) as err:
        accounts.sign_in("ada", PASSWORD, client="10.0.0.1")  # from there, even the right one waits
    assert 0 < err.value.retry_after_s <= limit.window_s + 1
    assert "too many failed sign-ins" in str(err.value)
    assert accounts.sign_in("ada", PASSWORD, client="10.0.0.2").cookie  # from elsewhere she is in
    clock.advance(limit.window_s + 1)
    assert accounts.sign_in("ada", PASSWORD, client="10.0.0.1").cookie


def test_the_slower_rate_per_name_bounds_guesses_from_many_addresses(store: Store, clock: FakeClock) -> None:
    per_name = Limit(4, 3600.0)
    throttle = LoginThrottle(clock.now, limits={**LIMITS, "name": per_name})
    accounts = service(store, clock, throttle=throttle)
    try:
        for i in range(per_name.failures):
            with pytest.raises(BadCredentials):
                accounts.sign_in("ada", f"guess number {i}", client=f"10.0.0.{i}")
        with pytest.raises(Throttled) as err:
            accounts.sign_in("ada", PASSWORD, client="10.0.9.9")
        assert per_name.window_s - 10 <= err.value.retry_after_s <= per_name.window_s + 1
        clock.advance(per_name.window_s + 1)
        assert accounts.sign_in("ada", PASSWORD, client="10.0.9.9").cookie
    finally:
        accounts.close()


def test_one_address_trying_many_names_is_stopped(store: Store, clock: FakeClock) -> None:
    per_address = Limit(3, 300.0)
    throttle = LoginThrottle(clock.now, limits={**LIMITS, "address": per_address})
    accounts = service(store, clock, throttle=throttle)
    try:
        for name in ("amy", "ann", "ava"):
            with pytest.raises(BadCredentials):
                accounts.sign_in(name, "a guess of some length", client="10.0.0.9")
        with pytest.raises(Throttled):
            accounts.sign_in("ada", PASSWORD, client="10.0.0.9")
        assert accounts.sign_in("ada", PASSWORD, client="10.0.0.8").cookie
    finally:
        accounts.close()


def test_an_attempt_counts_from_its_reservation_and_a_success_takes_it_back() -> None:
    now = [0.0]
    limits = {"name+address": Limit(2, 10.0), "address": Limit(100, 10.0), "name": Limit(3, 60.0)}
    throttle = LoginThrottle(lambda: now[0], limits=limits)
    first = throttle.reserve("ada", "a")
    second = throttle.reserve("ada", "a")
    with pytest.raises(Throttled):
        throttle.reserve("ada", "a")  # two unsettled attempts already count as two failures
    first.failed()
    second.succeeded()  # the right password: its attempt and a's failures at ada are forgotten
    throttle.reserve("ada", "a").failed()
    cancelled = throttle.reserve("ada", "a")
    with pytest.raises(Throttled) as err:
        throttle.reserve("ada", "b")  # three at ada from anywhere: the per-name limit
    assert err.value.retry_after_s == 60  # until the first failure, at 0 s, leaves the minute's window
    cancelled.cancelled()  # never checked (the server was busy): not counted
    throttle.reserve("ada", "b").failed()
    now[0] = 61.0
    assert throttle.reserve("ada", "a") is not None and throttle.reserve("ada", "b") is not None


def test_parallel_guesses_are_counted_before_any_is_checked(accounts: AccountService) -> None:
    """Finding 1: 30 guesses at once for one name from one address were all checked (29 × 401)."""
    guesses = 30
    start = threading.Barrier(guesses)
    outcomes: list[str] = []

    def guess(i: int) -> None:
        start.wait()
        try:
            accounts.sign_in("ada", f"guess number {i}", client="10.0.0.1")
            outcomes.append("signed in")
        except Throttled:
            outcomes.append("429")
        except BadCredentials:
            outcomes.append("401")

    threads = [threading.Thread(target=guess, args=(i,)) for i in range(guesses)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    allowed = LIMITS["name+address"].failures
    assert Counter(outcomes) == {"401": allowed, "429": guesses - allowed}
    assert accounts.work.peak <= accounts.work.workers


def test_password_work_is_bounded_and_a_full_queue_refuses_before_counting(
    store: Store, clock: FakeClock
) -> None:
    """Finding 2: every sign-in hashed at once on the server's threads."""
    work = PasswordWork(workers=1, queue=1)
    accounts = service(store, clock, work=work)
    gate = threading.Event()
    try:
        held = work.submit(gate.wait)  # the one worker is busy until the gate opens
        queued = accounts.begin_sign_in("ada", PASSWORD, client="10.0.0.1")  # waits its turn
        with pytest.raises(Busy) as err:
            accounts.begin_sign_in("ada", "a guess of some length", client="10.0.0.2")
        assert err.value.retry_after_s >= 1 and "busy" in str(err.value)
        assert isinstance(err.value, Throttled)  # answered as one: 429 with Retry-After
        assert work.refused == 1 and work.waiting == 1 and not queued.done()
        gate.set()
        assert held.result(timeout=60) is True
        assert queued.result(timeout=60).cookie
        assert work.peak == 1
        # The refused attempt was never counted: 10.0.0.2 has all its tries at ada.
        for _ in range(LIMITS["name+address"].failures):
            accounts.throttle.reserve("ada", "10.0.0.2").failed()
        with pytest.raises(Throttled):
            accounts.throttle.reserve("ada", "10.0.0.2")
    finally:
        gate.set()
        accounts.close()


def test_changing_a_password_needs_the_current_one(accounts: AccountService) -> None:
    """Finding 7: setting a password needed neither the old one nor a browser."""
    first = accounts.sign_in("ada", PASSWORD, client="c")
    with pytest.raises(AccountError, match="current password is needed"):
        accounts.begin_password_change("ada", None, NEW, client="c").result()
    with pytest.raises(BadCredentials, match="current password is wrong"):
        accounts.begin_password_change("ada", "not it at all", NEW, client="c").result()
    with pytest.raises(AccountError, match="at least 8"):
        accounts.begin_password_change("ada", PASSWORD, "short", client="c")
    assert accounts.web_session(first.cookie) is not None  # none of these changed anything
    signed = accounts.begin_password_change("ada", PASSWORD, NEW, client="c").result()
    assert accounts.web_session(signed.cookie) is not None
    assert accounts.web_session(first.cookie) is None  # every other browser is signed out
    with pytest.raises(BadCredentials):
        accounts.sign_in("ada", PASSWORD, client="c")
    assert accounts.sign_in("ada", NEW, client="c").cookie


def test_wrong_current_passwords_are_throttled_as_sign_ins(accounts: AccountService) -> None:
    for i in range(LIMITS["name+address"].failures):
        with pytest.raises(BadCredentials):
            accounts.begin_password_change("ada", f"guess number {i}", NEW, client="c").result()
    with pytest.raises(Throttled):
        accounts.begin_password_change("ada", PASSWORD, NEW, client="c")
    assert accounts.sign_in("ada", PASSWORD, client="elsewhere").cookie  # unchanged


def test_without_a_password_yet_none_is_asked(accounts: AccountService) -> None:
    """The first run's admin signs in with the link and has no password to give."""
    accounts.add_user("admin", "admin")
    signed = accounts.begin_password_change("admin", None, NEW, client="c").result()
    assert signed.session.user.username == "admin"
    assert accounts.sign_in("admin", NEW, client="c").cookie
