"""app/server.py: the writes of one turn of the event loop go out as one."""

from __future__ import annotations

import asyncio
from typing import Any

from app.server import JoinedWrites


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
