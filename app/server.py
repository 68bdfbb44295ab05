"""Running the app under uvicorn: in the foreground (``sparc serve``) or in a thread (tests, benchmarks).

uvicorn's own settings close idle keep-alive connections (``keep_alive_s``), bound open
connections and requests in flight (``max_connections``: 503 beyond) and bound how long shutdown
waits. What they do not bound is a request's head: uvicorn never closes a connection that sent
nothing, or half a head, and its httptools parser takes a head of any size (a 200 MB header was
accepted). :class:`HeadGuard` is the one thing of ours at that level: a wrapper around uvicorn's
own protocol (it holds one and hands it every call) that runs a second httptools parser over the
same bytes, only to know where each request's head begins and ends. A head must arrive whole
within ``request_head_timeout_s`` of its first byte (or of the connection, for the first) and be
at most ``max_header_bytes``; else the connection is closed (with a 431 for a head too large).
Limits per client address (a later need) belong here too: the wrapper sees each connection open.
"""

from __future__ import annotations

import asyncio
import gc
import logging
import socket
import threading
import time
from typing import Any, ClassVar, cast

import httptools
import uvicorn
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from app.config import Settings

log = logging.getLogger("uvicorn.error")  # uvicorn's own log: its startup lines are printed beside ours

#: What a connection beyond its address's share gets before it closes.
TOO_MANY = (
    b"HTTP/1.1 503 Service Unavailable\r\ncontent-length: 0\r\nretry-after: 5\r\nconnection: close\r\n\r\n"
)
#: What a head too large gets before the connection closes.
TOO_LARGE = b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-length: 0\r\nconnection: close\r\n\r\n"


class HeadGuard(asyncio.Protocol):
    """uvicorn's httptools protocol, with a bound on each request head's size and on its time.

    Built by uvicorn with its protocol's arguments (:func:`head_guard` gives it the bounds), it
    makes uvicorn's protocol with them and passes every event on; only a head that breaks a bound
    stops here. Its own parser sees the bytes first and calls :meth:`on_message_begin`,
    :meth:`on_url`, :meth:`on_header`, :meth:`on_headers_complete` (httptools' callbacks).
    """

    max_head_bytes = 16 * 1024
    head_timeout_s = 10.0
    body_timeout_s = 30.0
    """A request's body must arrive whole within this long of its head (or the connection closes)."""
    max_per_address = 1000
    """Connections one client address may hold open at once; beyond, 503 and closed."""
    open_by_address: ClassVar[dict[str, int]] = {}
    """Open connections per client address (each :func:`head_guard` class has its own)."""

    def __init__(self, **uvicorn_args: Any) -> None:
        self.inner = HttpToolsProtocol(**uvicorn_args)
        self.parser: httptools.HttpRequestParser | None = httptools.HttpRequestParser(self)
        """``None`` once the connection is no longer watched (upgraded, or refused by uvicorn)."""
        self.transport: asyncio.Transport | None = None
        self.in_head = True
        self.raw_bytes = 0
        """Bytes received while the current head was not yet whole."""
        self.part_bytes = 0
        """The current head's URL and headers, as the parser finished each."""
        self.too_large = False
        self.timer: asyncio.TimerHandle | None = None
        self.address: str | None = None
        """The client's address while its connection is counted in :attr:`open_by_address`."""

    # -- the connection, passed on ---------------------------------------------------------------

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.Transport, transport)  # uvloop's is one without the base class
        peer = self.transport.get_extra_info("peername")
        self.address = str(peer[0]) if isinstance(peer, tuple) and peer else None
        if self.address is not None:
            held = self.open_by_address.get(self.address, 0)
            if held >= self.max_per_address:
                self.address = None  # not counted: refused
                self.parser = None
                self.transport.write(TOO_MANY)
                self.transport.close()
                return
            self.open_by_address[self.address] = held + 1
        self.inner.connection_made(self.transport)
        self._start_clock()  # a connection that sends nothing is closed too

    def data_received(self, data: bytes) -> None:
        if self.transport is not None and self.transport.is_closing():
            return  # refused (too many from its address) or closed by a clock
        if self.parser is not None:
            try:
                self.parser.feed_data(data)
            except (httptools.HttpParserUpgrade, httptools.HttpParserError):
                self._stop_watching()  # uvicorn upgrades, or answers 400 and closes
            if self.in_head:
                self.raw_bytes += len(data)
            if (self.too_large or self.raw_bytes > self.max_head_bytes) and self.transport is not None:
                self.transport.write(TOO_LARGE)
                self.transport.close()
                self._stop_watching()
                return
        self.inner.data_received(data)

    def eof_received(self) -> None:
        self.inner.eof_received()

    def connection_lost(self, exc: Exception | None) -> None:
        self._stop_watching()
        if self.address is not None:
            left = self.open_by_address.get(self.address, 1) - 1
            if left > 0:
                self.open_by_address[self.address] = left
            else:
                self.open_by_address.pop(self.address, None)
            self.address = None
        if self.inner.transport is not None:  # it saw the connection (not refused at once)
            self.inner.connection_lost(exc)

    def pause_writing(self) -> None:
        self.inner.pause_writing()

    def resume_writing(self) -> None:
        self.inner.resume_writing()

    # -- the parser's callbacks -----------------------------------------------------------------

    def on_message_begin(self) -> None:
        """A request's first byte: its head starts (and its clock, unless the connection's runs)."""
        self.in_head, self.raw_bytes, self.part_bytes = True, 0, 0
        self._start_clock()

    def on_url(self, url: bytes) -> None:
        self._count(len(url))

    def on_header(self, name: bytes, value: bytes) -> None:
        self._count(len(name) + len(value) + 4)  # ": " and CRLF

    def _count(self, n: int) -> None:
        self.part_bytes += n
        self.too_large = self.too_large or self.part_bytes > self.max_head_bytes

    def on_headers_complete(self) -> None:
        """The head is whole: now its body's clock runs (until :meth:`on_message_complete`)."""
        self.in_head, self.raw_bytes, self.part_bytes = False, 0, 0
        self._cancel_clock()
        self.timer = asyncio.get_running_loop().call_later(self.body_timeout_s, self._too_slow)

    def on_message_complete(self) -> None:
        """The request is whole (a request without a body: right after its head)."""
        self._cancel_clock()

    # -- the clock -------------------------------------------------------------------------------

    def _start_clock(self) -> None:
        if self.timer is None and self.parser is not None:
            self.timer = asyncio.get_running_loop().call_later(self.head_timeout_s, self._too_slow)

    def _too_slow(self) -> None:
        """A head, or a body, did not arrive whole in time: the connection closes."""
        self.timer = None
        if self.transport is not None and not self.transport.is_closing():
            self.transport.close()

    def _cancel_clock(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
            self.timer = None

    def _stop_watching(self) -> None:
        self.parser = None
        self.in_head = False
        self._cancel_clock()


def head_guard(
    max_head_bytes: int, head_timeout_s: float, body_timeout_s: float = 30.0, max_per_address: int = 1000
) -> type[HeadGuard]:
    """:class:`HeadGuard` with these bounds, for uvicorn's ``http`` setting."""
    bounds = {
        "max_head_bytes": max_head_bytes,
        "head_timeout_s": head_timeout_s,
        "body_timeout_s": body_timeout_s,
        "max_per_address": max_per_address,
        "open_by_address": {},
    }
    return type("HeadGuard", (HeadGuard,), bounds)


def uvicorn_config(
    settings: Settings,
    *,
    host: str | None = None,
    port: int | None = None,
    log_level: str = "warning",
    **app_kwargs: Any,
) -> uvicorn.Config:
    """The server's config: shutdown waits at most ``graceful_shutdown_s`` for open event streams."""
    from app.main import create_app

    return uvicorn.Config(
        create_app(settings, **app_kwargs),
        host=host or settings.host,
        port=settings.port if port is None else port,
        log_level=log_level,
        http=head_guard(
            settings.max_header_bytes,
            settings.request_head_timeout_s,
            settings.request_body_timeout_s,
            settings.max_connections_per_address,
        ),
        loop="auto",  # uvloop where it is installed (not on Windows), else asyncio
        timeout_keep_alive=max(1, round(settings.keep_alive_s)),
        limit_concurrency=settings.max_connections,
        # X-Forwarded-For from the trusted proxies only (none by default): uvicorn's default trusts
        # loopback, and a local client then chose the address the sign-in throttle counts.
        proxy_headers=bool(settings.trusted_proxies),
        forwarded_allow_ips=list(settings.trusted_proxies) or None,
        # A line per request costs CPU on the decision path; off unless asked for.
        access_log=settings.access_log,
        lifespan="on",
        # Event streams never end by themselves: without a bound, shutdown would wait forever.
        timeout_graceful_shutdown=max(1, round(settings.graceful_shutdown_s)),
    )


class Server(uvicorn.Server):
    """uvicorn's server, which ends the event streams first when it stops.

    uvicorn stops accepting, then waits up to ``timeout_graceful_shutdown`` for open responses;
    an event stream never ends by itself, so it was cancelled mid-response when that ran out
    (an error and a traceback in the log). Ending the streams first lets them finish cleanly:
    each page is told the server is stopping, and reconnects when it is back.
    """

    def __init__(self, config: uvicorn.Config, *, freeze_heap: bool = False) -> None:
        super().__init__(config)
        self.freeze_heap = freeze_heap
        """Whether the heap as of the end of startup leaves the garbage collector's sight (below)."""
        self.frozen: int | None = None
        """How many objects that moved (None until then)."""

    async def startup(self, sockets: list[socket.socket] | None = None) -> None:
        if self.freeze_heap:
            warm_up()  # before the sockets open: no request waits for it
        await super().startup(sockets)
        if self.freeze_heap and self.started:
            self.frozen = freeze_heap()
            log.info("%d objects of the startup heap moved out of the garbage collector's sight", self.frozen)

    async def shutdown(self, sockets: list[socket.socket] | None = None) -> None:
        from app.web.events import end_streams

        end_streams(self.config.app)
        await super().shutdown(sockets)


def warm_up() -> None:
    """Import and run once what a live session's learner needs, so that it is loaded (and frozen,
    :func:`freeze_heap`) at startup rather than by the first session: torch and the learners'
    modules are imported on first use, and torch builds its operators' Python objects on their
    first call."""
    import numpy as np

    from app.learner import configure_torch, make_learner

    configure_torch()
    for name in ("sparc", "paper"):
        learner = make_learner(name, seed=0)
        for i in range(3):
            obs = np.array([0.2 * i, 0.5, 0.1], dtype=np.float32)
            learner.propose(obs)
            learner.learn(obs, i % 3)


def freeze_heap() -> int:
    """Move every object alive now (the imported modules, the app, its services, the learners'
    code after :func:`warm_up`) out of the garbage collector's generations; returns how many.

    A full collection walks every tracked object, and torch, numpy, SQLAlchemy, FastAPI and
    pydantic bring some hundreds of thousands: under 200 live sessions each full collection
    stopped every decision and event for 100–460 ms (``docs/scaling.md``, "The collector's
    pauses"). Frozen objects are still freed when their count of references falls to zero; only a
    cycle among them is never collected, and what the server builds at startup lives as long as
    the process anyway."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class ServerThread:
    """The app under a real uvicorn server in a background thread, on a free port."""

    def __init__(self, settings: Settings, *, port: int | None = None, **app_kwargs: Any) -> None:
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.server = Server(uvicorn_config(settings, host="127.0.0.1", port=self.port, **app_kwargs))
        self.thread = threading.Thread(target=self.server.run, name="uvicorn", daemon=True)

    def start(self, timeout: float = 30.0) -> ServerThread:
        """Start and wait until the server accepts connections."""
        self.thread.start()
        deadline = time.monotonic() + timeout
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the server did not start")
            time.sleep(0.02)
        return self

    def stop(self, timeout: float = 30.0) -> float:
        """Ask the server to stop; returns how long shutdown took (seconds)."""
        t0 = time.monotonic()
        self.server.should_exit = True
        self.thread.join(timeout=timeout)
        return time.monotonic() - t0

    def __enter__(self) -> ServerThread:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        self.stop()
