"""app/server.py: the writes of one turn of the event loop go out as one; the heap frozen at startup."""

from __future__ import annotations

import asyncio
import gc
import sys
import threading
import time
from pathlib import Path
from typing import Any

from app.config import Settings
from app.server import JoinedWrites, Server, free_port, freeze_heap, uvicorn_config


class Recording(asyncio.Transport):
    """A transport that keeps what is written to it."""

    def __init__(self) -> None:
        super().__init__()
        self.writes: list[bytes] = []
        self.closed = self.aborted = False

    def write(self, data: Any) -> None:
        self.writes.append(bytes(data))

    def is_closing(self) -> bool:
        return self.closed or self.aborted

    def close(self) -> None:
        self.closed = True

    def abort(self) -> None:
        self.aborted = True

    def get_extra_info(self, name: str, default: Any = None) -> Any:
        return ("127.0.0.1", 8000) if name == "sockname" else default


def test_a_head_and_a_body_of_one_turn_are_one_write_in_order() -> None:
    async def run() -> Recording:
        raw = Recording()
        joined = JoinedWrites(raw, asyncio.get_running_loop())
        joined.write(b"HTTP/1.1 200 OK\r\n\r\n")
        joined.write(memoryview(b"{}"))
        assert raw.writes == []  # held until the end of this turn
        await asyncio.sleep(0)
        joined.write(b"next")
        await asyncio.sleep(0)
        assert joined.get_extra_info("sockname") == ("127.0.0.1", 8000)  # the rest is the transport's
        return raw

    assert asyncio.run(run()).writes == [b"HTTP/1.1 200 OK\r\n\r\n{}", b"next"]


def test_close_writes_what_is_held_first_and_abort_drops_it() -> None:
    async def run() -> tuple[Recording, Recording]:
        loop = asyncio.get_running_loop()
        closed, aborted = Recording(), Recording()
        joined_close, joined_abort = JoinedWrites(closed, loop), JoinedWrites(aborted, loop)
        joined_close.write(b"last")
        joined_close.close()
        joined_abort.write(b"never")
        joined_abort.abort()
        await asyncio.sleep(0)  # the flushes due find nothing held
        return closed, aborted

    closed, aborted = asyncio.run(run())
    assert closed.writes == [b"last"] and closed.closed
    assert aborted.writes == [] and aborted.aborted


def _serve_in_thread(tmp_path: Path, *, freeze: bool) -> tuple[int, bool]:
    """Start a real server (``freeze_heap`` as given) in a thread; the freeze count and whether
    the sparc learner's code was loaded by the end of startup; then stop it and unfreeze."""
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'f.db'}")
    server = Server(uvicorn_config(settings, host="127.0.0.1", port=free_port()), freeze_heap=freeze)
    thread = threading.Thread(target=server.run, daemon=True)
    gc.unfreeze()
    thread.start()
    try:
        deadline = time.monotonic() + 60
        while not server.started or (freeze and server.frozen is None):
            assert thread.is_alive() and time.monotonic() < deadline, "the server did not start"
            time.sleep(0.02)
        return gc.get_freeze_count(), "app.learner.sparc" in sys.modules
    finally:
        server.should_exit = True
        thread.join(timeout=30)
        gc.unfreeze()  # the test process's objects back in the collector's sight


def test_serve_freezes_the_heap_after_loading_the_learners(tmp_path: Path) -> None:
    frozen, loaded = _serve_in_thread(tmp_path, freeze=True)
    # Everything imported by then (torch alone is some 100,000 objects) left the generations.
    assert frozen > 100_000
    assert loaded
    assert "torch" in sys.modules


def test_no_freeze_unless_asked(tmp_path: Path) -> None:
    frozen, _ = _serve_in_thread(tmp_path, freeze=False)
    assert frozen == 0


def test_freeze_heap_returns_what_it_moved_and_the_collector_no_longer_walks_it() -> None:
    gc.unfreeze()
    kept = [[i] for i in range(1000)]  # containers alive now: tracked by the collector
    try:
        moved = freeze_heap()
        assert moved == gc.get_freeze_count() >= len(kept)
        assert not any(obj is kept[0] for obj in gc.get_objects())
        assert Settings().freeze_heap is True  # `sparc serve` does it unless SPARC_FREEZE_HEAP=false
    finally:
        gc.unfreeze()
    assert any(obj is kept[0] for obj in gc.get_objects())
