"""Running the app under uvicorn: in the foreground (``sparc serve``) or in a thread (tests, benchmarks).

uvicorn's own limits close idle keep-alive connections and bound concurrent connections; two more
are ours (:func:`guarded_httptools`): a request head must arrive whole within
``request_head_timeout_s`` (uvicorn never closes a connection that sent nothing, or half a head)
and be at most ``max_header_bytes`` (uvicorn's httptools parser has no limit: a 200 MB header was
accepted). With h11 (the pure-Python fallback), ``h11_max_incomplete_event_size`` bounds the head.
"""

from __future__ import annotations

import asyncio
import gc
import importlib.util
import socket
import threading
import time
from typing import Any

import uvicorn

from app.config import Settings


def fast_stack() -> tuple[str, str]:
    """uvicorn's ``(http, loop)``: httptools and uvloop when installed, else h11 and asyncio."""
    http = "httptools" if importlib.util.find_spec("httptools") else "h11"
    loop = "uvloop" if importlib.util.find_spec("uvloop") else "asyncio"
    return http, loop


class JoinedWrites:
    """A transport that joins the writes of one turn of the event loop into one (``write`` last).

    uvicorn writes a response's head and its body separately, one ``send`` system call each (on
    loopback each also wakes the client): 14% of the server's GIL-held time at load. Held until
    the end of the loop's turn, they go out together; nothing waits longer than that turn, and a
    ``close`` writes what is held first.
    """

    def __init__(self, transport: asyncio.Transport, loop: asyncio.AbstractEventLoop) -> None:
        self._transport, self._loop = transport, loop
        self._held: list[bytes] = []

    def write(self, data: bytes) -> None:
        if not self._held:
            self._loop.call_soon(self.flush)
        self._held.append(bytes(data))

    def flush(self) -> None:
        """Write what is held now."""
        if self._held:
            data, self._held = b"".join(self._held), []
            if not self._transport.is_closing():
                self._transport.write(data)

    def close(self) -> None:
        self.flush()
        self._transport.close()

    def abort(self) -> None:
        self._held = []
        self._transport.abort()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._transport, name)


def guarded_httptools(max_head_bytes: int, head_timeout_s: float) -> type[asyncio.Protocol]:
    """uvicorn's httptools protocol with a bound on a request head's size and on the time to send it."""
    from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

    class GuardedHttpTools(HttpToolsProtocol):
        _in_head = True
        _head_bytes = 0
        _head_timer: asyncio.TimerHandle | None = None

        def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
            super().connection_made(transport)
            # Every write of the connection, the protocol's and its responses', in order.
            self.transport = JoinedWrites(transport, self.loop)  # type: ignore[assignment]
            self._await_head()

        def _await_head(self) -> None:
            self._in_head, self._head_bytes = True, 0
            if self._head_timer is not None:
                self._head_timer.cancel()
            self._head_timer = self.loop.call_later(head_timeout_s, self._head_too_slow)

        def _head_too_slow(self) -> None:
            if self._in_head and not self.transport.is_closing():
                self.transport.close()

        def data_received(self, data: bytes) -> None:
            super().data_received(data)
            if self._in_head and not self.transport.is_closing():
                # Bytes of a head not yet complete: refuse past the bound, before it grows on.
                self._head_bytes += len(data)
                if self._head_bytes > max_head_bytes:
                    self.transport.write(
                        b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-length: 0\r\n"
                        b"connection: close\r\n\r\n"
                    )
                    self.transport.close()

        def on_headers_complete(self) -> None:
            self._in_head = False
            if self._head_timer is not None:
                self._head_timer.cancel()
                self._head_timer = None
            super().on_headers_complete()

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if not self.transport.is_closing():
                self._await_head()

        def connection_lost(self, exc: Exception | None) -> None:
            if self._head_timer is not None:
                self._head_timer.cancel()
            super().connection_lost(exc)

    return GuardedHttpTools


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

    # The C parser and event loop cut the server's CPU per request (docs/web.md, "Speed").
    http, loop = fast_stack()
    protocol: Any = http
    if http == "httptools":
        protocol = guarded_httptools(settings.max_header_bytes, settings.request_head_timeout_s)
    return uvicorn.Config(
        create_app(settings, **app_kwargs),
        host=host or settings.host,
        port=settings.port if port is None else port,
        log_level=log_level,
        http=protocol,
        loop=loop,
        timeout_keep_alive=max(1, round(settings.keep_alive_s)),
        limit_concurrency=settings.max_connections,
        h11_max_incomplete_event_size=settings.max_header_bytes,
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

    async def shutdown(self, sockets: list[socket.socket] | None = None) -> None:
        from app.web.events import end_streams

        end_streams(self.config.app)
        await super().shutdown(sockets)


def warm_up() -> None:
    """Import and run once what a live session's learner needs, so that it is loaded (and frozen,
    :func:`freeze_heap`) at startup rather than by the first session: torch is imported on first
    use, and it builds its operators' Python objects on their first call."""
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
    pydantic bring some hundreds of thousands: each took 145–190 ms of CPU under 200 live sessions,
    a stall of every decision and event (``docs/scaling.md``, "The collector's pauses"). Frozen objects are
    still freed when their count of references falls to zero; only a cycle among them is never
    collected, and what the server builds at startup lives as long as the process anyway."""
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
