"""The lifespan: open the database, start the live sessions, and close both on shutdown.

On a database where nobody can sign in as admin yet (the first run), it prints a one-time sign-in
link in the terminal, as Jupyter prints its token URL.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator, Callable
from contextlib import AbstractAsyncContextManager, asynccontextmanager

import anyio.to_thread
from fastapi import FastAPI

from app.accounts import AccountService, PasswordWork
from app.config import Settings
from app.learner import configure_torch
from app.live.broker import Broker
from app.live.clock import Clock, SystemClock
from app.live.leased import Leases
from app.live.policies import AttentionPause, IdlePause, Limits, Policy
from app.live.presence import Presence, Unattended
from app.live.service import LiveService
from app.sessions.model_files import ModelShelf
from app.store import Store, open_database
from app.studies.live import StudySteps
from app.studies.service import StudyService
from app.web.deps import Services

log = logging.getLogger(__name__)


def sign_in_url(settings: Settings, secret: str) -> str:
    """The first run's link, for the address the server listens on."""
    host = "127.0.0.1" if settings.host in ("0.0.0.0", "::", "") else settings.host
    host = f"[{host}]" if ":" in host else host
    return f"http://{host}:{settings.port}/login/once?token={secret}"


def _start(settings: Settings, clock: Clock | None) -> Services:
    configure_torch()  # the server's process starts here (uvicorn imports no torch before)
    db = open_database(settings.database_url)
    db.check_compatible()
    if not db.is_up_to_date():
        db.upgrade()
    # With leases, other server processes write to this database too: take turns on a SQLite file.
    store = Store(db, shared=settings.lease_s is not None)
    broker = Broker(per_owner=settings.max_streams_per_user, per_session=settings.max_streams_per_session)
    clock = clock or SystemClock()
    steps = StudySteps(store)
    presence = Presence()  # which pages and clients are there (the streams tell it)
    # The rules this server's live sessions run by (app/live/policies.py), each one named.
    policies: list[Policy] = [
        Limits(store, per_user=settings.max_running_per_user, total=settings.max_running_sessions),
        AttentionPause(),
        steps,
        Unattended(presence),  # nothing runs unattended (docs/supervision.md)
    ]
    if settings.idle_pause_s is not None:
        policies.append(IdlePause(clock, broker, settings.idle_pause_s))
    if settings.lease_s is not None:  # several processes on one database (docs/scaling.md)
        policies.append(Leases(store.leases, clock, lease_s=settings.lease_s, owner=settings.server_id))
    live = LiveService(
        store,
        broker,
        clock=clock,
        history_steps=settings.history_steps,
        workers=settings.decision_workers,
        shelf=ModelShelf(settings.models_dir, max_bytes=settings.max_model_bytes),
        policies=policies,
        presence=presence,
    )
    accounts = AccountService(
        store,
        now=clock.now,
        session_ttl_s=settings.session_ttl_s,
        link_ttl_s=settings.sign_in_link_ttl_s,
        work=PasswordWork(workers=settings.password_workers, queue=settings.password_queue),
    )
    secret = accounts.first_run_link()
    if secret is not None:
        minutes = round(settings.sign_in_link_ttl_s / 60)
        print(
            f"\n    No one can sign in yet. Open this link within {minutes} min to sign in as admin "
            f"(it works once), then set a password:\n\n        {sign_in_url(settings, secret)}\n",
            flush=True,
        )
    live.start()
    studies = StudyService(store, live, now=accounts.now, steps=steps)
    return Services(
        settings=settings, store=store, broker=broker, live=live, accounts=accounts, studies=studies
    )


def _stop(services: Services) -> None:
    services.live.stop()
    services.accounts.close()
    services.store.close()


def make_lifespan(
    settings: Settings, clock: Clock | None = None
) -> Callable[[FastAPI], AbstractAsyncContextManager[None]]:
    """A lifespan that builds the services on start (in a thread: it touches the database)."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        services = await anyio.to_thread.run_sync(_start, settings, clock)
        app.state.services = services
        try:
            yield
        finally:
            await anyio.to_thread.run_sync(_stop, services)
            app.state.services = None

    return lifespan
