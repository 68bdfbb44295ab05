"""Settings of the server, read from the environment (prefix ``SPARC_``) and validated at start."""

from __future__ import annotations

import ipaddress
from typing import Annotated

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from app.domain import COUNTDOWN_MAX_S, COUNTDOWN_MIN_S

#: Live workers by default (``docs/scaling.md``); the live service's too.
DECISION_WORKERS = 2


def comma_separated(value: object) -> object:
    """A comma-separated environment variable's items (stripped, empty ones dropped); else ``value``."""
    if isinstance(value, str):
        return [item for item in (part.strip() for part in value.split(",")) if item]
    return value


class Settings(BaseSettings):
    """Everything the server can be told; bad values stop it at start with a clear message."""

    model_config = SettingsConfigDict(env_prefix="SPARC_", extra="ignore", frozen=True)

    database_url: str = "sqlite:///./data/sparc.db"
    """SQLAlchemy URL of the database (SQLite file or PostgreSQL)."""
    host: str = "127.0.0.1"
    """Interface ``sparc serve`` listens on."""
    port: int = Field(default=8000, ge=1, le=65535)
    """TCP port ``sparc serve`` listens on."""
    countdown_s: float | None = 3.0
    """Default countdown of a new session, seconds (3 s as in the method's human study); null: none."""
    max_body_bytes: int = Field(default=64 * 1024, ge=1024)
    """Requests with a larger body are refused with 413 before they are parsed."""
    graceful_shutdown_s: float = Field(default=2.0, gt=0, le=60)
    """How long shutdown waits for open connections (event streams never close by themselves)."""
    history_steps: int = Field(default=400, ge=10, le=100_000)
    """How many recent steps a live page's first snapshot carries for its charts."""
    decision_workers: int = Field(default=DECISION_WORKERS, ge=1, le=256)
    """Threads that run every decision (the page's and the API's alike) and every time-out, and
    reload the running sessions at start; other requests run in FastAPI's own thread pool, and
    torch and database work never run on the event loop. A decision holds the GIL most of its
    time, so more threads only share it (``docs/scaling.md``)."""
    freeze_heap: bool = True
    """``sparc serve`` loads the learners' code before its sockets open and then moves the heap out
    of the garbage collector's sight (``app/server.py``, :func:`~app.server.freeze_heap`): a full
    collection then walks what the live sessions built, not every imported module's objects, and
    pauses the server for some milliseconds instead of some hundreds (``docs/scaling.md``)."""
    access_log: bool = False
    """One log line per request (uvicorn's access log); off by default: it costs CPU per decision."""

    # -- people and security (docs/security.md) ----------------------------------------------------
    allowed_hosts: Annotated[tuple[str, ...], NoDecode] = ("127.0.0.1", "localhost", "::1")
    """Host names the server answers to (comma-separated in ``SPARC_ALLOWED_HOSTS``); others get 400.
    Guards against DNS rebinding: add the name people type when the server is on a network."""
    session_ttl_s: float = Field(default=12 * 3600, ge=60, le=30 * 24 * 3600)
    """How long a browser stays signed in (seconds)."""
    sign_in_link_ttl_s: float = Field(default=900, ge=30, le=24 * 3600)
    """How long the first run's one-time sign-in link is valid (seconds)."""
    secure_cookies: bool | None = None
    """Mark the sign-in cookie ``Secure``; unset: when the request came over HTTPS."""
    models_dir: str = "./models"
    """The folder of pretrained models a session may start from, chosen by name (``sparc retrain --out``)."""
    max_model_bytes: int = Field(default=16 * 1024 * 1024, ge=1024, le=1024 * 1024 * 1024)
    """The largest model file read or uploaded."""
    max_running_per_user: int = Field(default=10, ge=1, le=10_000)
    """Running sessions one person may have at once (pause or end one to start another)."""
    max_running_sessions: int = Field(default=200, ge=1, le=100_000)
    """Running sessions the server keeps at once."""
    max_streams_per_user: int = Field(default=20, ge=1, le=10_000)
    """Event streams one person may have open at once (a live page's tab is one; 429 beyond)."""
    max_streams_per_session: int = Field(default=10, ge=1, le=10_000)
    """Event streams that may follow one session at once (429 beyond)."""
    idle_pause_s: float | None = Field(default=600.0, ge=1, le=7 * 24 * 3600)
    """A running session with no event stream open and no API call for this long pauses at its next
    time-out, instead of running it (null: never)."""
    keep_alive_s: float = Field(default=5.0, gt=0, le=300)
    """Idle keep-alive connections are closed after this long (uvicorn's ``timeout_keep_alive``)."""
    max_connections: int = Field(default=4000, ge=10, le=100_000)
    """Open connections plus requests in flight beyond which new requests get 503 (uvicorn's
    ``limit_concurrency``; an open event stream counts twice). Keep it under the process's file limit."""
    max_header_bytes: int = Field(default=16 * 1024, ge=1024, le=1024 * 1024)
    """Requests whose head is larger are refused (431 or a closed connection)."""
    request_head_timeout_s: float = Field(default=10.0, gt=0, le=300)
    """A connection that has not sent a whole request head after this long is closed (slowloris)."""
    request_body_timeout_s: float = Field(default=30.0, gt=0, le=3600)
    """A request whose body has not arrived whole this long after its head: the connection is closed."""
    max_connections_per_address: int = Field(default=1000, ge=1, le=100_000)
    """Connections one client address may hold open at once (503 and closed beyond), so that one
    client cannot take every one of ``max_connections``. Behind a reverse proxy every client has
    the proxy's address: raise it there, and let the proxy bound its clients."""
    lease_s: float | None = Field(default=None, ge=1, le=3600)
    """Several server processes on one (PostgreSQL) database: each drives the live sessions whose
    lease it holds, renewed every third of this; a dead one's sessions are taken over after it
    (``docs/scaling.md``). Unset (null): one process drives every session, no leases."""
    server_id: str | None = Field(default=None, min_length=1, max_length=64)
    """This process's name in the lease table; unset: host, pid and a random part."""

    # -- signing in (docs/security.md, "Signing in") ----------------------------------------------
    trusted_proxies: Annotated[tuple[str, ...], NoDecode] = ()
    """Addresses (or networks, ``10.0.0.0/8``) of the reverse proxies in front of the server, whose
    ``X-Forwarded-For`` and ``X-Forwarded-Proto`` are believed (comma-separated in
    ``SPARC_TRUSTED_PROXIES``; uvicorn's ``forwarded_allow_ips``). Empty (the default): nobody's;
    the client is the connection's peer. Behind a proxy, name it here, or every sign-in seems to
    come from the proxy's one address and shares its limits."""
    password_workers: int = Field(default=2, ge=1, le=64)
    """argon2 hashes (sign-ins, password changes) at once, each on a thread of its own: one costs
    64 MiB and about half a second of a core, so about one per core."""
    password_queue: int = Field(default=16, ge=0, le=10_000)
    """Sign-ins that may wait for a password worker; past them, 429 with ``Retry-After`` before
    any hashing."""

    @field_validator("trusted_proxies", mode="before")
    @classmethod
    def _proxies_list(cls, value: object) -> object:
        return comma_separated(value)

    @field_validator("trusted_proxies")
    @classmethod
    def _proxies_addresses(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        bad = []
        for proxy in value:
            try:
                ipaddress.ip_network(proxy, strict=False)
            except ValueError:
                bad.append(proxy)
        if bad:
            raise ValueError(
                f"trusted_proxies are IP addresses or networks (10.0.0.5, 10.0.0.0/8), comma-separated; "
                f"not {', '.join(repr(b) for b in bad)}"
            )
        return value

    @field_validator("countdown_s", mode="before")
    @classmethod
    def _countdown_none(cls, value: object) -> object:
        # An environment variable cannot hold None: accept the usual spellings of "no countdown".
        if isinstance(value, str) and value.strip().lower() in ("", "null", "none", "off"):
            return None
        return value

    @field_validator("countdown_s")
    @classmethod
    def _countdown_in_range(cls, value: float | None) -> float | None:
        if value is not None and not COUNTDOWN_MIN_S <= value <= COUNTDOWN_MAX_S:
            raise ValueError(f"countdown_s must be in [{COUNTDOWN_MIN_S}, {COUNTDOWN_MAX_S}] s or null")
        return value

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _hosts_list(cls, value: object) -> object:
        return comma_separated(value)

    @field_validator("allowed_hosts")
    @classmethod
    def _hosts_plain(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        hosts = tuple(h.strip().lower().strip("[]") for h in value)
        bad = [h for h in hosts if not h or any(c in h for c in "/@ ") or (":" in h and h.count(":") < 2)]
        if not hosts or bad:
            raise ValueError(
                f"allowed_hosts are host names without scheme or port, comma-separated; got {value!r}"
            )
        return hosts

    @field_validator("lease_s", mode="before")
    @classmethod
    def _lease_none(cls, value: object) -> object:
        if isinstance(value, str) and value.strip().lower() in ("", "null", "none", "off"):
            return None
        return value

    @field_validator("idle_pause_s", mode="before")
    @classmethod
    def _idle_none(cls, value: object) -> object:
        if isinstance(value, str) and value.strip().lower() in ("", "null", "none", "off", "never"):
            return None
        return value

    @field_validator("database_url")
    @classmethod
    def _url_not_blank(cls, value: str) -> str:
        if not value.strip():
            raise ValueError("database_url must not be empty")
        return value.strip()
