"""The live path at load: the human pace, paced loads, the closed loop, SSE, server CPU per decision.

    .venv/bin/python -m bench.live_load [--quick] [--only NAME ...] [--json FILE]

Each scenario runs its own ``sparc serve`` (a fresh SQLite file, WAL, ``synchronous=FULL``) on
loopback. *Paced*: ``n`` sessions each decided ``hz`` times a second, with random phases, by
``procs`` client processes (the sessions split between them), keep-alive connections
(``bench.live.Connection``), one SSE client process following 10 of the sessions. *Closed*: 4
clients deciding again as soon as their answer arrives. *Server CPU per decision* is the server
process's user + system time over the run (``/proc/<pid>/stat``) divided by the decisions, and its
split: the event loop's thread (``/proc/<pid>/task/<pid>/stat``) is the HTTP stack; the other
threads' CPU is split by py-spy samples (``--no-split`` skips it) that are not waits, each sample
given to the first of its frames, from the innermost out, that belongs to a part: the learner
(``app/learner``), storage (``app/store``, SQLAlchemy, sqlite3), serialisation (pydantic, the
JSON encoders, ``app/web/schemas.py``, ``app/web/events.py``), the HTTP stack (uvicorn, h11,
starlette, FastAPI, anyio, asyncio), and the rest (engine, child model, live layer, threads).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import random
import subprocess
import tempfile
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from bench.common import Context, Summary, git_commit, machine_info, table, verdict
from bench.live import (
    Listeners,
    Live,
    Server,
    Trace,
    closed_loop,
    create_sessions,
    paced_load,
    py_spy,
    run_load,
    spy_start,
    warm_up,
)


@dataclass(frozen=True, slots=True)
class Scenario:
    """One load: ``n`` sessions × ``hz`` decisions/s for ``seconds`` by ``procs`` client processes."""

    name: str
    learner: str
    n: int
    hz: float
    seconds: float
    procs: int
    closed: bool = False
    servers: int = 1
    """Server processes with leases on one SQLite file (``bench.live_multi``), clients split over them."""
    streams: int = 10
    """Sessions followed by an event stream (their delivery times are the SSE figures)."""


#: The pace people supervise at: a decision every 2.5 s on each of 200 sessions, a page (an event
#: stream) open on every one, for two minutes.
HUMAN_PACE = Scenario(
    "human pace: sparc 200 × 0.4/s, 120 s, a stream per session", "sparc", 200, 0.4, 120.0, 4, streams=200
)

FULL = (
    HUMAN_PACE,
    Scenario("sparc 50 × 4/s, 1 client process", "sparc", 50, 4.0, 15.0, 1),
    Scenario("sparc 50 × 4/s, 4 client processes", "sparc", 50, 4.0, 15.0, 4),
    Scenario("random 50 × 4/s, 4 client processes", "random", 50, 4.0, 15.0, 4),
    Scenario("sparc 50 × 1/s, 4 client processes", "sparc", 50, 1.0, 20.0, 4),
    Scenario("sparc 200 × 1/s, 4 client processes", "sparc", 200, 1.0, 20.0, 4),
    Scenario("closed loop, 4 clients, random", "random", 4, 0.0, 8.0, 1, closed=True),
    Scenario("closed loop, 4 clients, sparc", "sparc", 4, 0.0, 8.0, 1, closed=True),
    # One client: the serial bound. Four clients should do at least as well (docs/scaling.md).
    Scenario("closed loop, 1 client, sparc", "sparc", 1, 0.0, 8.0, 1, closed=True),
    Scenario("closed loop, 4 clients, random, 2 server processes", "random", 4, 0.0, 8.0, 1, True, 2),
    Scenario("closed loop, 4 clients, sparc, 2 server processes", "sparc", 4, 0.0, 8.0, 1, True, 2),
)
QUICK = (
    Scenario("sparc 5 × 4/s, 2 client processes", "sparc", 5, 4.0, 2.0, 2),
    Scenario("closed loop, 2 clients, random", "random", 2, 0.0, 1.5, 1, closed=True),
)
PARTS = ("learner", "storage", "serialisation", "HTTP stack", "rest")


@dataclass(slots=True)
class Result:
    """One scenario's figures (latencies in ms)."""

    name: str
    decisions: int
    errors: int
    first_errors: list[str]
    elapsed_s: float
    rtt: dict[str, float]
    sse: dict[str, float]
    server_cpu_ms_per_decision: float
    split: dict[str, float] = field(default_factory=dict)
    """Server CPU per decision per part, ms (empty when not sampled)."""

    @property
    def rate(self) -> float:
        """Decisions per second."""
        return self.decisions / self.elapsed_s if self.elapsed_s else 0.0


def percentiles(values: list[float]) -> dict[str, float]:
    s = Summary.of(values)
    return {"n": s.n, "p50": s.median, "p90": s.p90, "p99": s.p99, "max": s.max}


# -- client processes ----------------------------------------------------------------------------


def _client_main(url: str, token: str, sessions: list[Live], hz: float, seconds: float, seed: int) -> Any:
    os.environ["SPARC_TOKEN"] = token
    trace = run_load(paced_load(url, sessions, hz, seconds, seed=seed))
    return trace.latencies_ms, trace.errors, trace.error_samples, trace.sent


def paced(server: Server, sessions: list[Live], sc: Scenario) -> Trace:
    """The sessions split over ``sc.procs`` client processes; their traces merged."""
    shares = [sessions[i :: sc.procs] for i in range(sc.procs)]
    trace = Trace()
    if sc.procs == 1:
        return run_load(paced_load(server.url, sessions, sc.hz, sc.seconds, seed=1))
    ctx = mp.get_context("spawn")
    with ctx.Pool(sc.procs) as pool:
        args = [(server.url, server.token, share, sc.hz, sc.seconds, i) for i, share in enumerate(shares)]
        for lat, errors, samples, sent in pool.starmap(_client_main, args):
            trace.latencies_ms += lat
            trace.errors += errors
            trace.error_samples += samples
            trace.sent.update(sent)
    trace.decisions = len(trace.latencies_ms)
    return trace


# -- the server's CPU, split ------------------------------------------------------------------------

_RULES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("learner", ("app/learner/", "torch/")),
    ("storage", ("app/store/", "sqlalchemy/", "sqlite3/", "psycopg")),
    ("serialisation", ("pydantic", "json/", "app/web/schemas.py", "app/web/events.py", "encoders.py")),
    ("HTTP stack", ("uvicorn/", "h11", "starlette/", "fastapi/", "anyio/", "asyncio/", "httptools")),
)


#: Leaves of a sample whose thread waits (for a lock, a queue, a future, the fsync of a commit).
WAITS = ("Condition.wait", "Queue.get", "Future.result", "Event.wait", "do_commit", "select", "sleep")


def part_of(stack: list[str]) -> str:
    """The part a sample belongs to: the first of its frames, innermost first, that names one."""
    for frame in reversed(stack):
        for part, marks in _RULES:
            if any(m in frame for m in marks):
                return part
    return "rest"


def split_of(path: Path) -> dict[str, float]:
    """Shares per part of a py-spy raw record's samples of the threads other than the event loop's,
    leaving out samples of a thread that waits."""
    counts: Counter[str] = Counter()
    for line in path.read_text(errors="replace").splitlines():
        if not line.strip():
            continue
        stack_text, n = line.rsplit(" ", 1)
        stack = stack_text.split(";")
        if not stack[0].startswith("Thread._bootstrap") or any(w in stack[-1] for w in WAITS):
            continue  # the event loop's thread (measured on its own), or a wait
        counts[part_of(stack)] += int(n)
    total = sum(counts.values())
    return {p: counts[p] / total for p in PARTS} if total else {}


def split_gil_of(path: Path) -> dict[str, float]:
    """Shares per part of a ``py-spy record --gil`` (only the thread holding the GIL is sampled):
    every thread's samples, the event loop's C code (a bare ``Runner.run``) being the HTTP stack."""
    counts: Counter[str] = Counter()
    for line in path.read_text(errors="replace").splitlines():
        if line.strip():
            stack_text, n = line.rsplit(" ", 1)
            stack = stack_text.split(";")
            counts[part_of(stack)] += int(n)
    total = sum(counts.values())
    return {p: counts[p] / total for p in PARTS} if total else {}


def spy_gil_start(pid: int, seconds: float, out: Path) -> subprocess.Popen[bytes] | None:
    """py-spy over ``pid``, sampling only the thread that holds the GIL."""
    exe = py_spy()
    if exe is None:
        return None
    args = [exe, "record", "-p", str(pid), "-d", str(max(1, round(seconds))), "-r", "250", "--gil"]
    args += ["-f", "raw", "-o", str(out), "--nonblocking"]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def main_thread_cpu_s(pid: int) -> float:
    """CPU time of a process's main thread (the event loop's), user + system, s."""
    fields = Path(f"/proc/{pid}/task/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def cpu_parts(total_ms: float, loop_ms: float, shares: dict[str, float]) -> dict[str, float]:
    """Server CPU per decision per part (ms): the event loop's thread is the HTTP stack; the other
    threads' CPU is split by their samples' shares."""
    rest = max(0.0, total_ms - loop_ms)
    parts = {p: rest * shares.get(p, 0.0) for p in PARTS}
    parts["HTTP stack"] += loop_ms
    return parts


# -- a scenario ------------------------------------------------------------------------------------


def run_scenario(
    sc: Scenario, folder: Path, *, split: bool, env: dict[str, str] | None = None, gil: bool = False
) -> Result:
    """One scenario on a fresh server in ``folder``."""
    if sc.servers > 1:
        return _multi(sc)
    with Server(folder, env=env) as server:
        warm_up(server, [sc.learner])
        sessions = asyncio.run(create_sessions(server.url, sc.n, sc.learner, seed=7))
        spy_out = folder / "spy.txt"
        start = spy_gil_start if gil else spy_start
        spy = start(server.pid, sc.seconds, spy_out) if split and py_spy() else None
        cpu0, loop0, t0 = server.cpu_s(), main_thread_cpu_s(server.pid), time.perf_counter()
        sse: list[float] = []
        if sc.closed:
            trace, elapsed = run_load(closed_loop(server.url, sessions, sc.seconds))
        else:
            ids = [s.id for s in random.Random(3).sample(sessions, min(sc.streams, sc.n))]
            with Listeners(server.url, ids) as listeners:
                trace = paced(server, sessions, sc)
            elapsed = time.perf_counter() - t0
            arrivals = listeners.arrivals
            sse = [(arrivals[p] - t) * 1000 for p, t in trace.sent.items() if p in arrivals]
        cpu, loop = server.cpu_s() - cpu0, main_thread_cpu_s(server.pid) - loop0
        shares: dict[str, float] = {}
        if spy is not None and spy.wait(timeout=120) == 0 and spy_out.exists():
            shares = split_gil_of(spy_out) if gil else split_of(spy_out)
    decisions = len(trace.latencies_ms)
    per = 1000 / max(1, decisions)
    if gil:
        parts = {p: cpu * per * shares.get(p, 0.0) for p in PARTS} if shares else {}
    else:
        parts = cpu_parts(cpu * per, loop * per, shares) if shares else {}
    return Result(
        sc.name,
        decisions,
        trace.errors,
        trace.error_samples[:3],
        elapsed,
        percentiles(trace.latencies_ms),
        percentiles(sse),
        cpu * per,
        parts,
    )


def _multi(sc: Scenario) -> Result:
    """A closed loop over ``sc.servers`` processes on one SQLite file (no CPU split)."""
    from bench.live_multi import closed_trace

    trace, elapsed, cpu = closed_trace(sc.servers, sc.n, sc.learner, sc.seconds, sqlite=True)
    per = 1000 / max(1, trace.decisions)
    summary = percentiles(trace.latencies_ms)
    errors = trace.error_samples[:3]
    return Result(
        sc.name, trace.decisions, trace.errors, errors, elapsed, summary, percentiles([]), cpu * per
    )


def markdown(results: list[Result]) -> str:
    """The results as two Markdown tables."""
    out = ["| load | decisions | errors | p50 | p90 | p99 | max | SSE p50 | SSE p99 | server CPU/decision |"]
    out.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in results:
        q, s = r.rtt, r.sse
        sse = ("–", "–") if not s["n"] else (f"{s['p50']:.1f} ms", f"{s['p99']:.1f} ms")
        name = f"{r.name} ({r.rate:.0f}/s)" if "closed" in r.name else r.name
        out.append(
            f"| {name} | {r.decisions} | {r.errors} | {q['p50']:.1f} ms | {q['p90']:.1f} ms | "
            f"{q['p99']:.1f} ms | {q['max']:.0f} ms | {sse[0]} | {sse[1]} | "
            f"{r.server_cpu_ms_per_decision:.2f} ms |"
        )
    split = [r for r in results if r.split]
    if split:
        out += ["", "| load: server CPU per decision | " + " | ".join(PARTS) + " |"]
        out.append("|---|" + "---:|" * len(PARTS))
        for r in split:
            total = r.server_cpu_ms_per_decision or 1.0
            cells = [f"{r.split[p]:.2f} ms ({r.split[p] / total:.0%})" for p in PARTS]
            out.append(f"| {r.name} | " + " | ".join(cells) + " |")
    return "\n".join(out)


#: What people need (docs/scaling.md): at the human pace a round trip's p99 (ms), the delivery of a
#: decision's event to every open stream, p99 (ms), and no errors.
PACED_TARGETS = ((HUMAN_PACE.name, 50.0, 100.0),)
#: What a scripted supervisor needs: four clients in a closed loop (decisions/s, no errors).
CLOSED_TARGETS = (("closed loop, 4 clients, sparc", 300.0),)


def targets(results: list[Result]) -> str:
    """The issue's targets against the loads that ran (a target whose load did not run is left out)."""
    by_name = {r.name: r for r in results}
    rows: list[tuple[str, str, str]] = []
    for name, rtt_ms, sse_ms in PACED_TARGETS:
        r = by_name.get(name)
        if r is None:
            continue
        p99 = r.rtt["p99"] if r.rtt["n"] else float("inf")
        rows.append(
            (
                f"{name}: p99 ≤ {rtt_ms:.0f} ms, no errors",
                f"{p99:.1f} ms, {r.errors} errors",
                verdict(p99 <= rtt_ms and r.errors == 0),
            )
        )
        if r.sse["n"]:
            rows.append(
                (
                    f"{name}: SSE p99 ≤ {sse_ms:.0f} ms",
                    f"{r.sse['p99']:.1f} ms",
                    verdict(r.sse["p99"] <= sse_ms),
                )
            )
    for name, rate in CLOSED_TARGETS:
        r = by_name.get(name)
        if r is None:
            continue
        rows.append(
            (
                f"{name}: ≥ {rate:,.0f} decisions/s, no errors",
                f"{r.rate:,.0f}/s, {r.errors} errors",
                verdict(r.rate >= rate and r.errors == 0),
            )
        )
    if not rows:
        return ""
    return "Targets (what the users need, docs/scaling.md):\n\n" + table(
        ("target", "measured", ""), rows, "lrl"
    )


INTRO = (
    "`python -m bench.live_load`: one `sparc serve` per load, a fresh SQLite file (WAL, "
    "`synchronous=FULL`), loopback, keep-alive connections; paced loads with random phases split over "
    "client processes, one SSE client process following 10 sessions (every session at the human "
    "pace); the closed loop's rate in its "
    "name. *Server CPU per decision*: the server process's user + system time over the run divided "
    "by the decisions; split below into the event loop's thread (its own CPU: the HTTP stack) and "
    "the other threads' CPU shared out by py-spy samples that are not waits (learner, storage, "
    "serialisation, HTTP in the thread pool, the rest). The load generator shares the 2 cores. "
    "*2 server processes*: two `sparc serve` with leases on one SQLite file, whose writers take "
    "turns (`app/store/between.py`), each driving the sessions its half of the clients created "
    "there; CPU per decision is both servers'."
)


def measure(plan: Sequence[Scenario], *, split: bool, gil: bool = False) -> list[Result]:
    """Every scenario of ``plan``, each on a fresh server."""
    results = []
    with tempfile.TemporaryDirectory(prefix="sparc-live-load-") as tmp:
        for i, sc in enumerate(plan):
            sub = Path(tmp) / f"s{i}"
            sub.mkdir()
            results.append(run_scenario(sc, sub, split=split and py_spy() is not None, gil=gil))
            print(f"  {sc.name}: done (load average {os.getloadavg()[0]:.2f})", flush=True)
    return results


def run(ctx: Context) -> str:
    """The section for ``python -m bench`` (``--only load``)."""
    results = measure(QUICK if ctx.quick else FULL, split=ctx.profile)
    errors = [f"{r.name}: first errors {r.first_errors}" for r in results if r.errors]
    return "\n\n".join(part for part in [INTRO, markdown(results), targets(results), *errors] if part)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, a smoke run")
    parser.add_argument("--only", action="append", default=[], help="scenarios whose name contains this")
    parser.add_argument("--no-split", action="store_true", help="no py-spy sampling of the server")
    parser.add_argument("--json", type=Path, help="write the figures here too")
    parser.add_argument(
        "--gil", action="store_true", help="split by samples of the thread holding the GIL (py-spy --gil)"
    )
    args = parser.parse_args(argv)
    scenarios = QUICK if args.quick else FULL
    plan = [s for s in scenarios if not args.only or any(o in s.name for o in args.only)]
    if not plan:
        parser.error(f"no scenario matches --only {args.only}")
    info = machine_info()
    print(f"machine: {info.get('cpu', '?')}, {info.get('nproc', '?')} cores; commit {git_commit()}")
    print(f"load average before: {os.getloadavg()[0]:.2f}", flush=True)
    results = measure(plan, split=not args.no_split, gil=args.gil)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print(markdown(results))
    if verdicts := targets(results):
        print("\n" + verdicts)
    for r in results:
        if r.errors:
            print(f"{r.name}: first errors {r.first_errors}")
    if args.json:
        args.json.write_text(json.dumps([asdict(r) for r in results], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
