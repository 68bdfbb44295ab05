"""What the decision's fast path saves: the app's CPU per decision with it and without, in one process.

    .venv/bin/python -m bench.fast_path [--rounds 6] [--n 300] [--learner random]

Two apps (``create_app``, each its own SQLite file, ``synchronous=FULL``), one with the fast path
(``app/web/fast.py``) and one with ``fast_decisions=False``, are called straight as ASGI apps from
one event loop (no uvicorn, no sockets: what is left is the app's own work), one decision at a
time, in alternating rounds of ``n`` decisions so the machine's other load falls on both alike.
The figure is the process's CPU time (all threads: the loop, the live workers, the writer) per
decision, median over the rounds; on a shared machine it is the robust one, the wall time is not.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import tempfile
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from app.config import Settings
from app.main import create_app
from bench.common import machine_info, provision

Headers = list[tuple[bytes, bytes]]


async def call(app: Any, method: str, path: str, headers: Headers, body: bytes = b"") -> tuple[int, bytes]:
    """One request straight through the ASGI app: its status and body."""
    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": method,
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "root_path": "",
        "query_string": b"",
        "headers": [*headers, (b"content-length", str(len(body)).encode())],
        "client": ("127.0.0.1", 50000),
        "server": ("127.0.0.1", 8000),
    }
    given = False
    status, chunks = 0, []

    async def receive() -> dict[str, Any]:
        nonlocal given
        if given:
            await asyncio.Event().wait()  # no disconnect: the client stays
        given = True
        return {"type": "http.request", "body": body, "more_body": False}

    async def send(message: dict[str, Any]) -> None:
        nonlocal status
        if message["type"] == "http.response.start":
            status = message["status"]
        else:
            chunks.append(message.get("body", b""))

    await app(scope, receive, send)
    return status, b"".join(chunks)


@asynccontextmanager
async def running(folder: Path, fast: bool, learner: str) -> AsyncIterator[Any]:
    """An app with its lifespan running, and a closure that makes one decision."""
    url = f"sqlite:///{folder / ('fast.db' if fast else 'route.db')}"
    token = provision(url)
    settings = Settings(database_url=url, countdown_s=None, fast_decisions=fast)
    app = create_app(settings)
    headers: Headers = [
        (b"host", b"127.0.0.1"),
        (b"authorization", f"Bearer {token}".encode()),
        (b"content-type", b"application/json"),
    ]
    async with app.router.lifespan_context(app):
        body = json.dumps({"child": "high", "learner": learner, "seed": 3}).encode()
        status, out = await call(app, "POST", "/api/sessions", headers, body)
        assert status == 201, out
        sid = json.loads(out)["id"]
        status, out = await call(app, "GET", f"/api/sessions/{sid}/proposal", headers)
        pending = [json.loads(out)["proposal_id"]]

        async def decide() -> None:
            body = json.dumps({"proposal_id": pending[0], "action": None}).encode()
            status, out = await call(app, "POST", f"/api/sessions/{sid}/decisions", headers, body)
            assert status == 200, out
            pending[0] = json.loads(out)["next_proposal"]["proposal_id"]

        yield app, decide


async def measure(rounds: int, n: int, learner: str) -> dict[str, list[float]]:
    """CPU ms per decision of each round, with the fast path and without."""
    per: dict[str, list[float]] = {"fast path": [], "FastAPI route": []}
    with tempfile.TemporaryDirectory() as tmp:
        async with (
            running(Path(tmp), True, learner) as (fast_app, fast),
            running(Path(tmp), False, learner) as (_route_app, route),
        ):
            for _ in range(20):  # warm both up: first compiles, caches, the token kept
                await fast()
                await route()
            for _ in range(rounds):
                for name, decide in (("fast path", fast), ("FastAPI route", route)):
                    cpu0 = time.process_time()
                    for _ in range(n):
                        await decide()
                    per[name].append((time.process_time() - cpu0) * 1000 / n)
            assert fast_app.state.fast.served >= rounds * n
    return per


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--n", type=int, default=300)
    parser.add_argument("--learner", default="random")
    args = parser.parse_args(argv)
    info = machine_info()
    print(f"machine: {info['cpu']}, {info['nproc']} cores; commit {info['commit']}")
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    per = asyncio.run(measure(args.rounds, args.n, args.learner))
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    for name, values in per.items():
        shown = ", ".join(f"{v:.2f}" for v in values)
        print(f"  {name}: median {statistics.median(values):.3f} ms CPU/decision ({shown})")
    saved = statistics.median(per["FastAPI route"]) - statistics.median(per["fast path"])
    print(f"  saved: {saved:.3f} ms CPU per decision ({args.learner}, {args.rounds} rounds of {args.n})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
