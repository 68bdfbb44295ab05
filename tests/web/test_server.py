"""app/server.py: uvicorn as configured from the settings, with the head guard around its protocol."""

from __future__ import annotations

import asyncio
from pathlib import Path

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from app.config import Settings
from app.server import HeadGuard, uvicorn_config


def test_the_config_carries_the_settings_bounds(tmp_path: Path) -> None:
    settings = Settings(
        database_url=f"sqlite:///{tmp_path / 'c.db'}",
        keep_alive_s=7,
        max_connections=321,
        max_header_bytes=4096,
        request_head_timeout_s=2.5,
        graceful_shutdown_s=3,
    )
    config = uvicorn_config(settings)
    guard = config.http
    assert isinstance(guard, type) and issubclass(guard, HeadGuard)
    assert (guard.max_head_bytes, guard.head_timeout_s) == (4096, 2.5)
    assert (config.timeout_keep_alive, config.limit_concurrency, config.timeout_graceful_shutdown) == (
        7,
        321,
        3,
    )
    assert config.access_log is False  # a line per request costs CPU: off unless asked for
    assert uvicorn_config(settings.model_copy(update={"access_log": True})).access_log is True


def test_the_guard_wraps_uvicorns_own_protocol(tmp_path: Path) -> None:
    config = uvicorn_config(Settings(database_url=f"sqlite:///{tmp_path / 'c.db'}"))
    config.load()
    from uvicorn.server import ServerState

    loop = asyncio.new_event_loop()  # uvicorn builds its protocol inside the server's loop
    try:
        guard = config.http_protocol_class(  # type: ignore[call-arg]
            config=config, server_state=ServerState(), app_state={}, _loop=loop
        )
        assert isinstance(guard, HeadGuard) and type(guard.inner) is HttpToolsProtocol
    finally:
        loop.close()
