"""Several server processes on one database (issue 15): the closed loop's rate with 1 and 2.

    .venv/bin/python -m bench.live_multi [--seconds 8] [--clients 8] [--learner random sparc] [--sqlite]

Each server is ``sparc serve`` with leases on (``SPARC_LEASE_S``), all on one fresh schema of the
PostgreSQL database at 127.0.0.1:5432 (db ``test``, as ``tests/databases.py``), or with
``--sqlite`` on one fresh SQLite file (WAL, ``synchronous=FULL``; the writers take turns,
``app/store/between.py``). The clients are
split evenly over the servers; each drives the sessions it created at its server (their owner)
and decides again as soon as its answer arrives (``bench.live.closed_loop``). Decisions per
second over all servers, and the servers' CPU per decision (user + system, ``/proc``).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import tempfile
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

from bench.live import Server, Trace, closed_loop, create_sessions, run_load, warm_up

PG = os.environ.get("SPARC_BENCH_PG", "postgresql://postgres@127.0.0.1:5432/test")


@contextlib.contextmanager
def schema() -> Iterator[str]:
    """A fresh schema's SQLAlchemy URL, dropped afterwards."""
    import psycopg

    name = f"bench_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(PG, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{name}"')
    try:
        yield PG.replace("postgresql://", "postgresql+psycopg://") + f"?options=-csearch_path%3D{name}"
    finally:
        with psycopg.connect(PG, autocommit=True) as conn:
            conn.execute(f'DROP SCHEMA "{name}" CASCADE')


def closed(
    n_servers: int, clients: int, learner: str, seconds: float, *, sqlite: bool = False
) -> tuple[float, float, int]:
    """(decisions/s, server CPU ms per decision, errors) with ``n_servers`` processes."""
    trace, elapsed, cpu = closed_trace(n_servers, clients, learner, seconds, sqlite=sqlite)
    return trace.decisions / elapsed, 1000 * cpu / max(1, trace.decisions), trace.errors


def closed_trace(
    n_servers: int, clients: int, learner: str, seconds: float, *, sqlite: bool = False
) -> tuple[Trace, float, float]:
    """The closed loop over ``n_servers`` processes: all clients' trace, elapsed s, servers' CPU s."""
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        url = f"sqlite:///{Path(tmp) / 'shared.db'}" if sqlite else stack.enter_context(schema())
        servers = []
        for i in range(n_servers):
            folder = Path(tmp) / f"s{i}"
            folder.mkdir()
            server = Server(folder, env={"SPARC_LEASE_S": "10", "SPARC_SERVER_ID": f"s{i}"})
            server.database_url = url
            servers.append(stack.enter_context(server))
        for server in servers:
            warm_up(server, [learner])
        share = max(1, clients // n_servers)
        groups = [
            asyncio.run(create_sessions(s.url, share, learner, seed=10 * i)) for i, s in enumerate(servers)
        ]
        cpu0 = sum(s.cpu_s() for s in servers)

        async def all_loops() -> list[tuple[Trace, float]]:
            runs = (closed_loop(s.url, g, seconds) for s, g in zip(servers, groups, strict=True))
            return list(await asyncio.gather(*runs))

        t0 = time.perf_counter()
        runs = run_load(all_loops())
        elapsed = time.perf_counter() - t0
        cpu = sum(s.cpu_s() for s in servers) - cpu0
    merged = Trace()
    for trace, _ in runs:
        merged.latencies_ms += trace.latencies_ms
        merged.decisions += trace.decisions
        merged.errors += trace.errors
        merged.error_samples += trace.error_samples[: 5 - len(merged.error_samples)]
    return merged, elapsed, cpu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--learner", nargs="+", default=["random", "sparc"])
    parser.add_argument("--servers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--sqlite", action="store_true", help="one SQLite file instead of PostgreSQL")
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.clients < 1 or min(args.servers) < 1:
        parser.error("--seconds, --clients and --servers must be positive")
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    print("| learner | server processes | clients | decisions/s | server CPU per decision | errors |")
    print("|---|---:|---:|---:|---:|---:|")
    for learner in args.learner:
        for n in args.servers:
            rate, cpu, errors = closed(n, args.clients, learner, args.seconds, sqlite=args.sqlite)
            print(f"| {learner} | {n} | {args.clients} | {rate:.0f} | {cpu:.2f} ms | {errors} |", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
