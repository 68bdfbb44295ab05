"""The load generator's HTTP client (``bench.live.Connection``): answers whole, in pieces, chunked,
and a kept-alive connection the server closed."""

from __future__ import annotations

import asyncio
import json

import pytest

from bench.live import Connection, parse_answer, run_load

HEAD = b"HTTP/1.1 200 OK\r\ncontent-type: application/json\r\n"


def test_an_answer_is_parsed_only_once_it_is_whole() -> None:
    whole = HEAD + b'content-length: 7\r\n\r\n{"a":1}' + b"HTTP/1.1 204"
    for cut in range(len(whole) - len(b"HTTP/1.1 204")):
        assert parse_answer(bytearray(whole[:cut])) is None
    answer = parse_answer(bytearray(whole))
    assert answer == ((200, b'{"a":1}', False), len(whole) - len(b"HTTP/1.1 204"))


def test_a_chunked_answer_and_a_closing_one() -> None:
    chunked = b"HTTP/1.1 409 Conflict\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n"
    chunked += b'3\r\n{"a\r\n4;x=y\r\n":2}\r\n0\r\n\r\n'
    for cut in range(len(chunked)):
        assert parse_answer(bytearray(chunked[:cut])) is None
    assert parse_answer(bytearray(chunked)) == ((409, b'{"a":2}', True), len(chunked))
    with pytest.raises(ValueError):
        parse_answer(bytearray(b"HTTP/1.1 200 OK\r\ncontent-length: many\r\n\r\n"))


def test_requests_on_a_real_socket_in_pieces_and_after_the_server_closed_it() -> None:
    """Answers sent a byte at a time arrive whole; a kept-alive connection the server closes just
    as a request goes out is opened again and that request sent again, once."""
    seen: list[bytes] = []

    async def read(reader: asyncio.StreamReader) -> bytes:
        head = await reader.readuntil(b"\r\n\r\n")
        length = int(head.lower().split(b"content-length: ")[1].split(b"\r\n")[0])
        body = await reader.readexactly(length)
        seen.append(body)
        return body

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        body = await read(reader)
        payload = json.dumps({"echo": json.loads(body), "n": len(seen)}).encode()
        answer = HEAD + b"content-length: %d\r\n\r\n" % len(payload) + payload
        for i in range(len(answer)):  # a byte at a time
            writer.write(answer[i : i + 1])
            await writer.drain()
        if len(seen) == 1:
            await read(reader)  # the next request arrives, and the connection is closed unanswered
        writer.close()

    async def main() -> list[tuple[int, object]]:
        server = await asyncio.start_server(serve, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        conn = Connection(f"http://127.0.0.1:{port}")
        try:
            return [await conn.request("POST", "/x", {"k": 1}), await conn.request("POST", "/x", {"k": 2})]
        finally:
            conn.close()
            server.close()
            await server.wait_closed()

    assert run_load(main()) == [(200, {"echo": {"k": 1}, "n": 1}), (200, {"echo": {"k": 2}, "n": 3})]
    assert seen == [b'{"k": 1}', b'{"k": 2}', b'{"k": 2}']  # the unanswered one sent again, once


def test_a_refused_connection_is_an_error_not_a_retry() -> None:
    async def main() -> None:
        server = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        server.close()
        await server.wait_closed()
        await Connection(f"http://127.0.0.1:{port}").request("GET", "/")

    with pytest.raises(ConnectionError):
        run_load(main())
