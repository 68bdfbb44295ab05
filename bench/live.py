"""Live latency under load: ``sparc serve`` on a real SQLite file, scripted supervisors over loopback.

(a) Paced: many sessions, each deciding at a fixed rate with a random phase; the decision round
trip, the errors, the time from a decision to the next proposal's event at an SSE client, and the
server's memory per live session. (b) Closed loop: 1, 4, 16 clients deciding with no pause, per
learner. The baseline, in the same run: the same decisions through the engine and the store in
this process, so the cost of HTTP and SSE is a ratio.

Run: ``.venv/bin/python -m bench.live [--quick]`` (``python -m bench`` runs it too).
Load is loopback only, bounded in sessions and seconds.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Coroutine, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np

from app.supervisor import paper_rule
from bench.common import (
    ROOT,
    Context,
    Summary,
    auth_headers,
    available,
    fmt,
    profile_text,
    provision,
    rss_kib,
    table,
    verdict,
)

ACTIONS = ("encouragement", "waving", "proposition")
PROFILES = ("high", "asymmetric", "low")
CLK_TCK = os.sysconf("SC_CLK_TCK")
T = TypeVar("T")


# ---------------------------------------------------------------------------------------------
# The server, as a subprocess
# ---------------------------------------------------------------------------------------------


def free_port() -> int:
    """A TCP port on loopback that nobody listens on right now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """``sparc serve`` on a fresh SQLite file in ``folder``, on a free port; stopped on exit."""

    def __init__(
        self, folder: Path, *, command: Sequence[str] | None = None, env: dict[str, str] | None = None
    ) -> None:
        self.folder = folder
        self.extra_env = env or {}
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.database_url = f"sqlite:///{folder / 'sparc.db'}"
        # ``python -m app`` from the tree this benchmark is in (the venv's ``sparc`` script imports the
        # tree it was installed from, which is another one in a git worktree).
        self.command = list(command or [sys.executable, "-m", "app"])
        self.command += ["serve"] if command is None else []
        self.proc: subprocess.Popen[bytes] | None = None
        self.log = folder / "server.log"

    def __enter__(self) -> Server:
        # A user and its token first; the load generators read it from SPARC_TOKEN.
        os.environ["SPARC_TOKEN"] = self.token = provision(self.database_url)
        env = os.environ.copy()
        env.update(
            SPARC_DATABASE_URL=self.database_url,
            SPARC_HOST="127.0.0.1",
            SPARC_PORT=str(self.port),
            SPARC_COUNTDOWN_S="null",
            # The benchmark's load is many sessions of one user, all with traffic.
            SPARC_MAX_RUNNING_PER_USER="10000",
            SPARC_MAX_RUNNING_SESSIONS="10000",
            SPARC_MAX_STREAMS_PER_USER="10000",  # a page's stream on every one of them
        )
        env.update(self.extra_env)
        with self.log.open("wb") as log:
            self.proc = subprocess.Popen(
                self.command, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT
            )
        self._wait_ready()
        return self

    def _wait_ready(self, timeout: float = 60.0) -> None:
        import httpx

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            assert self.proc is not None
            if self.proc.poll() is not None:
                raise RuntimeError(f"sparc serve exited with {self.proc.returncode}:\n{self.log_tail()}")
            try:
                if (
                    httpx.get(self.url + "/api/sessions", timeout=1.0, headers=auth_headers()).status_code
                    == 200
                ):
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise RuntimeError(f"sparc serve did not answer within {timeout:.0f} s:\n{self.log_tail()}")

    def log_tail(self, chars: int = 2000) -> str:
        """The end of the server's output."""
        try:
            return self.log.read_text(errors="replace")[-chars:]
        except OSError:
            return ""

    @property
    def pid(self) -> int:
        """The server's process id."""
        assert self.proc is not None
        return self.proc.pid

    def rss_kib(self) -> int:
        """The server's resident memory (KiB)."""
        return rss_kib(self.pid)

    def cpu_s(self) -> float:
        """CPU time the server has used so far (user + system, s)."""
        fields = Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK

    def __exit__(self, *_exc: object) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGINT)  # uvicorn's graceful shutdown
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)


QUIET_SERVER = """
import uvicorn
from app.config import Settings
from app.store import open_database
from app.server import uvicorn_config

settings = Settings()
db = open_database(settings.database_url)
db.upgrade()
db.dispose()
uvicorn.Server(uvicorn_config(settings, log_level="warning")).run()
"""
"""``sparc serve`` as it is but for ``log_level="warning"`` (no access log line per request)."""


def quiet_server_command() -> list[str]:
    """The command of the no-access-log variant of the server."""
    return [sys.executable, "-c", QUIET_SERVER]


# -- py-spy over the server --------------------------------------------------------------------


def py_spy() -> str | None:
    """The py-spy executable of this venv (or on PATH), if installed."""
    import shutil

    local = Path(sys.executable).with_name("py-spy")
    return str(local) if local.exists() else shutil.which("py-spy")


def spy_start(pid: int, seconds: float, out: Path) -> subprocess.Popen[bytes] | None:
    """Sample ``pid`` (all threads) for ``seconds`` into ``out`` (collapsed stacks), if py-spy is here."""
    exe = py_spy()
    if exe is None:
        return None
    args = [exe, "record", "-p", str(pid), "-d", str(max(1, round(seconds))), "-r", "250"]
    args += ["-f", "raw", "-o", str(out), "--nonblocking"]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def spy_summary(path: Path, *, top: int = 22) -> str:
    """Inclusive share of the server's own frames and the top self-time frames of a py-spy record."""
    import collections
    import re

    inclusive: collections.Counter[str] = collections.Counter()
    own: collections.Counter[str] = collections.Counter()
    total = 0
    for line in path.read_text(errors="replace").splitlines():
        if not line.strip():
            continue
        stack, n_text = line.rsplit(" ", 1)
        n = int(n_text)
        frames = [re.sub(r":\d+\)$", ")", f) for f in stack.split(";")]
        total += n
        for f in set(frames):
            inclusive[f] += n
        own[frames[-1]] += n
    if not total:
        return "(no samples)"

    def keep(frame: str) -> bool:
        return "(app/" in frame or "do_commit" in frame or "h11_impl" in frame or "(logging/" in frame

    lines = [f"{total} samples; inclusive share of the server's frames (and commits, HTTP, logging):"]
    lines += [f"{v / total:6.1%}  {k}" for k, v in inclusive.most_common() if keep(k)][:top]
    lines.append("")
    lines.append("self time (where the samples were):")
    lines += [f"{v / total:6.1%}  {k}" for k, v in own.most_common(12)]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Scripted supervisors over HTTP
# ---------------------------------------------------------------------------------------------


def rule(state: dict[str, float], child: dict[str, float]) -> str:
    """The paper's scripted supervisor on the proposal's state, with the child's own thresholds."""
    return paper_rule(state, child["motivation_threshold"], child["engagement_threshold"]).label


@dataclass(slots=True)
class Live:
    """One session as a supervisor sees it."""

    id: str
    child: dict[str, float]
    proposal: dict[str, Any]


@dataclass(slots=True)
class Trace:
    """What a load run measured on the client side."""

    latencies_ms: list[float] = field(default_factory=list)
    sent: dict[str, float] = field(default_factory=dict)
    """Next proposal id → ``perf_counter`` when the decision that made it was sent."""
    errors: int = 0
    error_samples: list[str] = field(default_factory=list)
    decisions: int = 0

    def error(self, what: str) -> None:
        """Count one failed request."""
        self.errors += 1
        if len(self.error_samples) < 5:
            self.error_samples.append(what)


def _client(url: str, connections: int) -> Any:
    import httpx

    limits = httpx.Limits(max_connections=connections, max_keepalive_connections=connections)
    return httpx.AsyncClient(base_url=url, limits=limits, timeout=httpx.Timeout(30.0), headers=auth_headers())


async def create_sessions(url: str, n: int, learner: str, *, seed: int = 0) -> list[Live]:
    """``n`` sessions with no countdown, children drawn from the three profiles, and their proposals."""
    rng = random.Random(seed)
    async with _client(url, 8) as client:
        sem = asyncio.Semaphore(8)

        async def one(i: int) -> Live:
            async with sem:
                body = {
                    "name": f"bench {learner} {i}",
                    "child": rng.choice(PROFILES),
                    "learner": learner,
                    "seed": seed + i,
                    "countdown_s": None,
                    "supervisor_kind": "api",
                }
                r = await client.post("/api/sessions", json=body)
                if r.status_code == 422:  # a server without supervisor_kind in its schema
                    body.pop("supervisor_kind")
                    r = await client.post("/api/sessions", json=body)
                r.raise_for_status()
                s = r.json()
                p = await client.get(f"/api/sessions/{s['id']}/proposal")
                p.raise_for_status()
                return Live(s["id"], s["child"], p.json())

        return list(await asyncio.gather(*(one(i) for i in range(n))))


class Connection:
    """One keep-alive HTTP/1.1 connection for JSON requests: a bare asyncio protocol.

    The load generator's own cost must stay small beside the server's on a 2-core machine:
    ``httpx.AsyncClient`` spent about 2.5 ms of CPU per request here, asyncio's streams (a
    ``readline`` per header) 0.36 ms. This one keeps what arrives in one buffer and parses an
    answer once its head and body are whole (``parse_answer``).
    """

    def __init__(self, url: str) -> None:
        from urllib.parse import urlsplit

        parts = urlsplit(url)
        self.host, self.port = parts.hostname or "127.0.0.1", parts.port or 80
        self._protocol: _Answers | None = None
        self._auth = "".join(f"{k}: {v}\r\n" for k, v in auth_headers().items())

    async def request(self, method: str, path: str, body: Any = None) -> tuple[int, Any]:
        """Send one request; ``(status, decoded JSON body)`` (text if it is not JSON).

        A kept-alive connection the server closed as idle just as the request went out is opened
        again and the request sent once more, as browsers do (our requests are safe to repeat).
        """
        reused = self._protocol is not None and not self._protocol.closed
        try:
            return await self._request(method, path, body)
        except ConnectionError:
            if not reused:
                raise
            return await self._request(method, path, body)

    async def _request(self, method: str, path: str, body: Any) -> tuple[int, Any]:
        if self._protocol is None or self._protocol.closed:
            loop = asyncio.get_running_loop()
            _, self._protocol = await loop.create_connection(_Answers, self.host, self.port)
        payload = b"" if body is None else json.dumps(body).encode()
        head = (
            f"{method} {path} HTTP/1.1\r\nHost: {self.host}:{self.port}\r\n{self._auth}"
            f"Content-Type: application/json\r\nContent-Length: {len(payload)}\r\n\r\n"
        )
        try:
            status, data, close = await self._protocol.ask(head.encode() + payload)
        except BaseException:
            self.close()
            raise
        if close:
            self.close()
        try:
            return status, json.loads(data)
        except ValueError:
            return status, data.decode(errors="replace")

    def close(self) -> None:
        """Close the socket (the next request opens a new one)."""
        if self._protocol is not None:
            self._protocol.close()
        self._protocol = None


class _Answers(asyncio.Protocol):
    """The socket of a :class:`Connection`: sends a request, resolves its answer when it is whole."""

    def __init__(self) -> None:
        self.transport: asyncio.Transport | None = None
        self.buffer = bytearray()
        self.waiter: asyncio.Future[tuple[int, bytes, bool]] | None = None
        self.closed = False

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.Transport, transport)  # uvloop's are not its subclasses

    def ask(self, request: bytes) -> asyncio.Future[tuple[int, bytes, bool]]:
        assert self.transport is not None and self.waiter is None
        self.waiter = asyncio.get_running_loop().create_future()
        self.transport.write(request)
        return self.waiter

    def data_received(self, data: bytes) -> None:
        self.buffer += data
        if self.waiter is None:
            return
        try:
            answer = parse_answer(self.buffer)
        except ValueError as exc:
            self._fail(ConnectionError(f"a malformed answer: {exc}"))
            return
        if answer is not None:
            (status, body, close), used = answer
            del self.buffer[:used]
            waiter, self.waiter = self.waiter, None
            if not waiter.done():
                waiter.set_result((status, body, close))

    def connection_lost(self, exc: Exception | None) -> None:
        self.closed = True
        self._fail(
            ConnectionError(
                f"the server closed the connection ({exc})" if exc else "the server closed the connection"
            )
        )

    def _fail(self, error: Exception) -> None:
        waiter, self.waiter = self.waiter, None
        if waiter is not None and not waiter.done():
            waiter.set_exception(error)
        self.close()

    def close(self) -> None:
        self.closed = True
        if self.transport is not None:
            self.transport.close()


def parse_answer(buffer: bytearray) -> tuple[tuple[int, bytes, bool], int] | None:
    """``((status, body, close), bytes used)`` of the first answer in ``buffer``, ``None`` if not whole."""
    end = buffer.find(b"\r\n\r\n")
    if end < 0:
        return None
    lines = bytes(buffer[:end]).split(b"\r\n")
    status = int(lines[0].split(None, 2)[1])
    length, chunked, close = 0, False, False
    for line in lines[1:]:
        key, _, value = line.partition(b":")
        key = key.strip().lower()
        if key == b"content-length":
            length = int(value)
        elif key == b"transfer-encoding" and b"chunked" in value.lower():
            chunked = True
        elif key == b"connection" and b"close" in value.lower():
            close = True
    start = end + 4
    if not chunked:
        if len(buffer) < start + length:
            return None
        return (status, bytes(buffer[start : start + length]), close), start + length
    out, at = bytearray(), start
    while True:  # chunks: a hex size line, the data, CRLF; a size of 0 and a CRLF end them
        line_end = buffer.find(b"\r\n", at)
        if line_end < 0:
            return None
        size = int(bytes(buffer[at:line_end]).split(b";")[0], 16)
        at = line_end + 2
        if len(buffer) < at + size + 2:
            return None
        if size == 0:
            return (status, bytes(out), close), at + 2
        out += buffer[at : at + size]
        at += size + 2


async def _decide(conn: Connection, live: Live, trace: Trace) -> None:
    p = live.proposal
    body = {"proposal_id": p["proposal_id"], "action": rule(p["state"], live.child)}
    t0 = time.perf_counter()
    try:
        status, data = await conn.request("POST", f"/api/sessions/{live.id}/decisions", body)
    except Exception as exc:  # timeouts, refused or dropped connections: all errors of the run
        trace.error(f"{type(exc).__name__}: {exc}")
        await asyncio.sleep(0.05)
        return
    t1 = time.perf_counter()
    if status != 200:
        trace.error(f"HTTP {status}: {str(data)[:200]}")
        got_status, got = await conn.request("GET", f"/api/sessions/{live.id}/proposal")
        if got_status == 200:
            live.proposal = got
        return
    trace.latencies_ms.append((t1 - t0) * 1000)
    trace.decisions += 1
    nxt = data["next_proposal"]
    trace.sent[nxt["proposal_id"]] = t0
    live.proposal = nxt


async def paced_load(
    url: str, sessions: list[Live], rate_hz: float, duration_s: float, *, seed: int
) -> Trace:
    """Every session decides ``rate_hz`` times a second for ``duration_s``, each with a random phase."""
    trace = Trace()
    period = 1.0 / rate_hz
    rng = random.Random(seed)
    conns = [Connection(url) for _ in sessions]
    for conn, live in zip(conns, sessions, strict=True):  # connect before the clock starts
        await conn.request("GET", f"/api/sessions/{live.id}")
    loop = asyncio.get_running_loop()
    end = loop.time() + duration_s

    async def supervise(conn: Connection, live: Live) -> None:
        due = loop.time() + rng.uniform(0, period)
        while True:
            await asyncio.sleep(max(0.0, due - loop.time()))
            if loop.time() >= end:
                return
            await _decide(conn, live, trace)
            due += period
            if due < loop.time():  # fell behind: keep the rate, drop the missed slots
                due = loop.time()

    try:
        await asyncio.gather(*(supervise(c, s) for c, s in zip(conns, sessions, strict=True)))
    finally:
        for c in conns:
            c.close()
    return trace


async def closed_loop(url: str, sessions: list[Live], duration_s: float) -> tuple[Trace, float]:
    """Each session's client decides again as soon as its answer arrives; ``(trace, elapsed s)``."""
    trace = Trace()
    conns = [Connection(url) for _ in sessions]
    for conn, live in zip(conns, sessions, strict=True):  # connect before the clock starts
        await _decide(conn, live, Trace())
    loop = asyncio.get_running_loop()
    start = loop.time()
    end = start + duration_s

    async def supervise(conn: Connection, live: Live) -> None:
        while loop.time() < end:
            await _decide(conn, live, trace)

    try:
        await asyncio.gather(*(supervise(c, s) for c, s in zip(conns, sessions, strict=True)))
    finally:
        for c in conns:
            c.close()
    return trace, loop.time() - start


# -- SSE listeners, in a process of their own so that the load's event loop does not delay them --


def _listen_main(url: str, ids: list[str], ready: Any, stop: Any, out: Any) -> None:
    arrived = asyncio.run(_listen(url, ids, ready, stop))
    out.put(arrived)


async def _listen(url: str, ids: list[str], ready: Any, stop: Any) -> dict[str, float]:
    arrived: dict[str, float] = {}
    connected = 0

    async def follow(client: Any, sid: str) -> None:
        nonlocal connected
        async with client.stream("GET", f"/api/sessions/{sid}/events") as r:
            kind = None
            async for line in r.aiter_lines():
                if line.startswith("event:"):
                    kind = line[6:].strip()
                elif line.startswith("data:") and kind is not None:
                    now = time.perf_counter()
                    if kind == "snapshot":
                        connected += 1
                        if connected == len(ids):
                            ready.set()
                    elif kind == "proposal":
                        pid = json.loads(line[5:])["proposal"]["proposal_id"]
                        arrived.setdefault(pid, now)
                elif not line:
                    kind = None

    import httpx

    async with httpx.AsyncClient(
        base_url=url,
        timeout=httpx.Timeout(None),
        limits=httpx.Limits(max_connections=len(ids) + 2),
        headers=auth_headers(),
    ) as client:
        tasks = [asyncio.create_task(follow(client, sid)) for sid in ids]
        while not stop.is_set():
            await asyncio.sleep(0.05)
            if all(t.done() for t in tasks):
                break
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return arrived


class Listeners:
    """SSE clients on a sample of sessions, in a child process; ``arrivals`` after exit."""

    def __init__(self, url: str, ids: list[str]) -> None:
        ctx = mp.get_context("spawn")
        self.ready, self.stop, self.out = ctx.Event(), ctx.Event(), ctx.Queue()
        self.proc = ctx.Process(
            target=_listen_main, args=(url, ids, self.ready, self.stop, self.out), daemon=True
        )
        self.arrivals: dict[str, float] = {}

    def __enter__(self) -> Listeners:
        self.proc.start()
        if not self.ready.wait(60):
            raise RuntimeError("the SSE listeners did not get their snapshots")
        return self

    def __exit__(self, *_exc: object) -> None:
        time.sleep(0.3)  # the last events are on their way
        self.stop.set()
        try:
            self.arrivals = self.out.get(timeout=30)
        finally:
            self.proc.join(timeout=10)
            if self.proc.is_alive():
                self.proc.kill()


# ---------------------------------------------------------------------------------------------
# The in-process baseline: the same decisions through the engine and the store
# ---------------------------------------------------------------------------------------------


@dataclass(slots=True)
class Baseline:
    """Decisions per second in this process: one commit per decision, and with a second in line."""

    learner: str
    decisions: int
    rate: float
    """With ``append_step``: the commit a decision waits for in the live layer."""
    latency: Summary
    rate_two_commits: float
    """With ``set_pending`` of the next proposal in line too (a second durable commit)."""


def baseline(learner: str, decisions: int, folder: Path) -> Baseline:
    """Propose, decide by the rule, commit the step, propose the next (and commit it as pending)."""
    import torch

    from app.domain import SessionSpec
    from app.sessions.build import start_session
    from app.sessions.coaching import expert_action
    from app.store import Pending, Store, open_database
    from app.supervisor import ScriptedSupervisor

    torch.set_num_threads(1)
    results: dict[bool, tuple[float, list[float]]] = {}
    for with_pending in (False, True):
        db = open_database(f"sqlite:///{folder / f'baseline-{learner}-{with_pending}.db'}")
        db.upgrade()
        store = Store(db)
        spec = SessionSpec(name="baseline", profile="high", learner=learner, seed=0, countdown_s=None)
        info, interaction = start_session(store, spec)
        sup = ScriptedSupervisor(spec.motivation_threshold or 0.6, spec.engagement_threshold or 0.6)
        from datetime import UTC, datetime

        lat = []
        start = time.perf_counter()
        for _ in range(decisions):
            t0 = time.perf_counter()
            proposal = interaction.propose()
            proposed_at = datetime.now(UTC)
            record = interaction.decide(sup(interaction.observation, proposal.action))
            record = replace(
                record,
                proposal_id=f"{info.id}:{record.step}",
                proposed_at=proposed_at,
                decided_at=datetime.now(UTC),
            )
            store.append_step(info.id, record, expert=expert_action(record.state, spec))
            interaction.propose()
            if with_pending:
                nxt = Pending(
                    f"{info.id}:{interaction.step_index}", interaction.step_index, datetime.now(UTC), None
                )
                store.set_pending(info.id, nxt)
            lat.append((time.perf_counter() - t0) * 1000)
        results[with_pending] = (decisions / (time.perf_counter() - start), lat)
        store.close()
    rate, lat = results[False]
    return Baseline(learner, decisions, rate, Summary.of(lat), results[True][0])


@dataclass(slots=True)
class CommitFloor:
    """What one durable SQLite commit costs on this disk, without SQLAlchemy or the schema."""

    single: Summary
    """ms per one-row transaction (WAL, ``synchronous=FULL``, ``BEGIN IMMEDIATE``)."""
    batch: int
    rows_per_s_batched: float
    """Rows per second when ``batch`` rows share one transaction (a group commit)."""


def commit_floor(folder: Path, n: int = 300, batch: int = 16) -> CommitFloor:
    """Time raw ``sqlite3`` commits in ``folder``: one row each, then ``batch`` rows each."""
    import sqlite3

    path = folder / "commit-floor.db"
    conn = sqlite3.connect(path, isolation_level=None)
    try:
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=FULL")
        conn.execute("CREATE TABLE t (id INTEGER PRIMARY KEY, payload TEXT)")
        row = "x" * 300  # about a step row
        times = []
        for _ in range(n):
            t0 = time.perf_counter()
            conn.execute("BEGIN IMMEDIATE")
            conn.execute("INSERT INTO t (payload) VALUES (?)", (row,))
            conn.execute("COMMIT")
            times.append((time.perf_counter() - t0) * 1000)
        start = time.perf_counter()
        groups = max(1, n // batch)
        for _ in range(groups):
            conn.execute("BEGIN IMMEDIATE")
            conn.executemany("INSERT INTO t (payload) VALUES (?)", [(row,)] * batch)
            conn.execute("COMMIT")
        rate = groups * batch / (time.perf_counter() - start)
    finally:
        conn.close()
    return CommitFloor(Summary.of(times), batch, rate)


# ---------------------------------------------------------------------------------------------
# The section
# ---------------------------------------------------------------------------------------------


@dataclass(slots=True)
class Paced:
    """One paced scenario's figures."""

    sessions: int
    rate_hz: float
    duration_s: float
    learner: str
    trace: Trace
    sse_ms: list[float]
    sse_sampled: int
    rss_before_kib: int
    rss_created_kib: int
    rss_after_kib: int
    server_cpu_s: float

    @property
    def rtt(self) -> Summary:
        """Round-trip summary (ms)."""
        return Summary.of(self.trace.latencies_ms)

    @property
    def sse(self) -> Summary:
        """SSE delivery summary (ms)."""
        return Summary.of(self.sse_ms)

    @property
    def kib_per_session(self) -> float:
        """Server memory per live session, after they all ran."""
        return (self.rss_after_kib - self.rss_before_kib) / self.sessions


def _learner_for_paced() -> str:
    from app.learner import DEFAULT_LEARNER, make_learner

    try:
        make_learner(DEFAULT_LEARNER, seed=0)
    except ImportError:
        return "paper"
    return DEFAULT_LEARNER


def run_paced(
    server: Server, n: int, rate_hz: float, duration_s: float, learner: str, *, sample: int, seed: int
) -> Paced:
    """Create ``n`` sessions, follow ``sample`` of them by SSE, and load them at ``rate_hz`` each."""
    rss0 = server.rss_kib()
    sessions = asyncio.run(create_sessions(server.url, n, learner, seed=seed))
    rss1 = server.rss_kib()
    ids = [s.id for s in random.Random(seed).sample(sessions, min(sample, n))]
    cpu0 = server.cpu_s()
    with Listeners(server.url, ids) as listeners:
        trace = run_load(paced_load(server.url, sessions, rate_hz, duration_s, seed=seed))
    cpu = server.cpu_s() - cpu0
    rss2 = server.rss_kib()
    sse = [
        (listeners.arrivals[pid] - t0) * 1000 for pid, t0 in trace.sent.items() if pid in listeners.arrivals
    ]
    return Paced(n, rate_hz, duration_s, learner, trace, sse, len(ids), rss0, rss1, rss2, cpu)


@dataclass(slots=True)
class Closed:
    """One closed-loop run."""

    learner: str
    clients: int
    decisions: int
    elapsed_s: float
    latency: Summary
    errors: int
    server_cpu_s: float
    client_cpu_s: float
    variant: str = ""

    @property
    def rate(self) -> float:
        """Decisions per second."""
        return self.decisions / self.elapsed_s


def run_closed(
    server: Server, learner: str, clients: int, duration_s: float, *, seed: int, variant: str = ""
) -> Closed:
    """``clients`` sessions, each decided again as soon as its answer arrives."""
    sessions = asyncio.run(create_sessions(server.url, clients, learner, seed=seed))
    cpu0, mine0 = server.cpu_s(), time.process_time()
    trace, elapsed = run_load(closed_loop(server.url, sessions, duration_s))
    cpu, mine = server.cpu_s() - cpu0, time.process_time() - mine0
    lat = Summary.of(trace.latencies_ms)
    return Closed(learner, clients, trace.decisions, elapsed, lat, trace.errors, cpu, mine, variant)


def run_load(main: Coroutine[Any, Any, T]) -> T:
    """Run a load's coroutine on uvloop when it is installed (the server's loop too), else asyncio's.

    The load generator shares the machine's two cores with the server; on uvloop, with
    :class:`Connection`, it spends less of them per decision (``docs/benchmarks.md``, part 7).
    """
    try:
        import uvloop
    except ImportError:
        return asyncio.run(main)
    with asyncio.Runner(loop_factory=uvloop.new_event_loop) as runner:
        return runner.run(main)


def warm_up(server: Server, learners: Sequence[str]) -> None:
    # The first session of each learner imports and builds it; keep that out of the figures.
    async def go() -> None:
        for name in learners:
            sessions = await create_sessions(server.url, 1, name, seed=999)
            conn = Connection(server.url)
            for _ in range(20):
                await _decide(conn, sessions[0], Trace())
            conn.close()

    asyncio.run(go())


def run(ctx: Context) -> str:
    """Measure and return the live section."""
    if ctx.quick:
        paced_plan = [(5, 4.0, 2.0), (10, 1.0, 2.0)]
        clients_plan, closed_s, base_n, sample = (1, 2), 1.5, 40, 3
    else:
        # The two loads, then 200 sessions at a person's pace (one decision per 2.5 s).
        paced_plan = [(50, 4.0, 25.0), (200, 1.0, 25.0), (200, 0.4, 25.0)]
        clients_plan, closed_s, base_n, sample = (1, 4, 16), 8.0, 1000, 10
    learner = _learner_for_paced()
    learners, _skipped = available(("paper", "sparc", "random"))
    paced: list[Paced] = []
    closed: list[Closed] = []
    bases: list[Baseline] = []
    profiles: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="sparc-bench-live-") as tmp:
        folder = Path(tmp)
        for i, (n, hz, secs) in enumerate(paced_plan):
            sub = folder / f"paced-{i}"
            sub.mkdir()
            with Server(sub) as server:
                warm_up(server, [learner])
                paced.append(run_paced(server, n, hz, secs, learner, sample=sample, seed=100 * i))
        sub = folder / "closed"
        sub.mkdir()
        with Server(sub) as server:
            warm_up(server, learners)
            for name in learners:
                for c in clients_plan:
                    closed.append(run_closed(server, name, c, closed_s, seed=1000 + c))
            if ctx.profile and py_spy() is not None:
                out = folder / "spy.txt"
                spy = spy_start(server.pid, closed_s, out)
                run_closed(server, "paper", clients_plan[-1], closed_s + 0.5, seed=7)
                if spy is not None and spy.wait(timeout=60) == 0 and out.exists():
                    profiles["server"] = spy_summary(out)
        # A candidate fix, measured: the same server without uvicorn's access log.
        sub = folder / "closed-quiet"
        sub.mkdir()
        with Server(sub, command=quiet_server_command()) as server:
            warm_up(server, ["paper"])
            for c in clients_plan[:2]:
                quiet = run_closed(server, "paper", c, closed_s, seed=1000 + c, variant="no access log")
                closed.append(quiet)
        for name in learners:
            bases.append(baseline(name, base_n, folder))
        floor = commit_floor(folder, n=60 if ctx.quick else 400)
        if ctx.profile:
            profiles["baseline"] = profile_text(lambda: baseline("paper", base_n // 2, folder), limit=40)
    return report(ctx, paced, closed, bases, floor, profiles)


def report(
    ctx: Context,
    paced: list[Paced],
    closed: list[Closed],
    bases: list[Baseline],
    floor: CommitFloor,
    profiles: dict[str, str],
) -> str:
    """The live section (Markdown), its figures written."""
    lines: list[str] = []
    lines.append(
        "`sparc serve` as a subprocess (`SPARC_DATABASE_URL` a fresh SQLite file in a temporary folder, "
        "WAL, `synchronous=FULL`; a free loopback port), one server per scenario. The load comes from "
        "this process: asyncio, one keep-alive HTTP/1.1 connection per session (`bench.live.Connection`, "
        "a minimal client: with `httpx.AsyncClient` an earlier run of this benchmark spent 2.5 ms of "
        "client CPU per decision, as much as half the server's, on a 2-core machine; the *client CPU* "
        "column shows what the load itself costs); the SSE clients (`httpx`) run in a process of "
        "their own. Sessions have no countdown (`countdown_s: null`), "
        "children drawn from the three profiles, and are decided by the paper's rule with the child's "
        "thresholds. Before the figures, each server runs one warm-up session per learner. "
        "*Round trip*: `POST /decisions` sent to its response read. *SSE delivery*: the decision sent "
        "to the next proposal's `proposal` event read by an SSE client. *Memory*: the server's "
        "`VmRSS` (`/proc/<pid>/status`) after the sessions ran, minus before they were created, per "
        "session."
    )
    lines.append("")
    lines.append("### Paced")
    lines.append("")
    rows = []
    for p in paced:
        rows.append(
            (
                f"{p.sessions} × {p.rate_hz:g}/s, {p.duration_s:.0f} s, `{p.learner}`",
                fmt(p.trace.decisions, 0),
                fmt(p.trace.decisions / p.duration_s, 0),
                f"{p.rtt.median:.1f}",
                f"{p.rtt.p99:.1f}",
                f"{p.rtt.max:.1f}",
                str(p.trace.errors),
                f"{p.sse.median:.1f} / {p.sse.p99:.1f} (n={p.sse.n}, {p.sse_sampled} streams)",
                f"{p.kib_per_session / 1024:.2f}",
                f"{p.server_cpu_s / max(1, p.trace.decisions) * 1000:.2f}",
            )
        )
    lines.append(
        table(
            (
                "scenario",
                "decisions",
                "per s",
                "round trip median (ms)",
                "p99",
                "max",
                "errors",
                "SSE delivery median / p99 (ms)",
                "MiB per session",
                "server CPU ms per decision",
            ),
            rows,
            "lrrrrrrrrr",
        )
    )
    for p in paced:
        if p.trace.error_samples:
            lines.append("")
            lines.append(
                f"Errors at {p.sessions} × {p.rate_hz:g}/s, for example: `{p.trace.error_samples[0]}`"
            )
    lines.append("")
    mem_rows = [
        (
            f"{p.sessions} sessions",
            fmt(p.rss_before_kib / 1024, 1),
            fmt(p.rss_created_kib / 1024, 1),
            fmt(p.rss_after_kib / 1024, 1),
            f"{(p.rss_created_kib - p.rss_before_kib) / p.sessions / 1024:.2f}",
            f"{p.kib_per_session / 1024:.2f}",
        )
        for p in paced
    ]
    lines.append(
        table(
            (
                "server RSS (MiB)",
                "before",
                "sessions created",
                "after the run",
                "per session, created",
                "after the run",
            ),
            mem_rows,
        )
    )
    lines.append("")
    lines.append(f"![latency CDF](img/{figure_cdf(paced, ctx).name})")

    lines.append("")
    lines.append("### Closed loop")
    lines.append("")
    base_by = {b.learner: b for b in bases}
    rows = []
    for c in closed:
        b = base_by.get(c.learner)
        rows.append(
            (
                f"`{c.learner}`" + (f", {c.variant}" if c.variant else ""),
                str(c.clients),
                fmt(c.rate, 0),
                f"{c.latency.median:.1f}",
                f"{c.latency.p99:.1f}",
                str(c.errors),
                f"{c.server_cpu_s / max(1, c.decisions) * 1000:.2f}",
                f"{c.client_cpu_s / max(1, c.decisions) * 1000:.2f}",
                f"{b.rate / c.rate:.1f}×" if b else "n/a",
            )
        )
    lines.append(
        table(
            (
                "learner",
                "clients",
                "decisions/s",
                "round trip median (ms)",
                "p99",
                "errors",
                "server CPU ms per decision",
                "client CPU ms per decision",
                "in-process ÷ HTTP",
            ),
            rows,
        )
    )
    lines.append("")
    lines.append(
        "The in-process baseline: the same decisions (propose, the rule, `Interaction.decide`, "
        "`Store.append_step`, the next proposal) on a SQLite file with the store's durable "
        "settings, one session, one commit per decision (the live layer commits the step and the "
        "next pending proposal together, grouping the commits of sessions that wait at once). The "
        "last column adds a second commit per decision, `Store.set_pending`, as the live layer did "
        "before it folded the pending proposal into the step's transaction:"
    )
    lines.append("")
    rows = [
        (
            f"`{b.learner}`",
            fmt(b.decisions, 0),
            fmt(b.rate, 0),
            f"{b.latency.median:.2f}",
            f"{b.latency.p99:.2f}",
            fmt(b.rate_two_commits, 0),
        )
        for b in bases
    ]
    lines.append(
        table(
            (
                "learner",
                "decisions",
                "decisions/s",
                "median (ms)",
                "p99 (ms)",
                "decisions/s, with set_pending in line",
            ),
            rows,
        )
    )
    lines.append("")
    f = floor.single
    lines.append(
        "The durability floor on this disk, in the same folder: raw `sqlite3`, WAL, `synchronous=FULL`, "
        f"`BEGIN IMMEDIATE`, one 300-byte row per transaction: median {f.median:.2f} ms, p99 "
        f"{f.p99:.2f} ms per commit ({1000 / f.median:,.0f} commits/s at the median); "
        f"{floor.batch} rows per transaction: {floor.rows_per_s_batched:,.0f} rows/s. "
        "One writer with one durable commit per decision cannot go faster than the first figure; "
        "with two, half of it."
    )
    lines.append("")
    lines.append(f"![closed loop](img/{figure_closed(closed, bases, ctx).name})")

    lines.append("")
    lines.append("Targets:")
    lines.append("")
    rows = []
    for p in paced:
        if p.rate_hz < 1:  # the person-paced load is context, not one of the targets
            continue
        limit = 15.0 if p.rate_hz >= 4 else 20.0
        rows.append(
            (
                f"round trip p99 ≤ {limit:g} ms at {p.sessions} × {p.rate_hz:g}/s",
                f"{p.rtt.p99:.1f} ms",
                verdict(p.rtt.p99 <= limit),
            )
        )
        rows.append(
            (
                f"no errors at {p.sessions} × {p.rate_hz:g}/s",
                str(p.trace.errors),
                verdict(p.trace.errors == 0),
            )
        )
        rows.append(
            (
                f"SSE delivery p99 ≤ 30 ms at {p.sessions} × {p.rate_hz:g}/s",
                f"{p.sse.p99:.1f} ms",
                verdict(p.sse.p99 <= 30),
            )
        )
        rows.append(
            (
                f"memory ≤ 2 MB per session ({p.sessions} sessions)",
                f"{p.kib_per_session / 1024:.2f} MiB",
                verdict(p.kib_per_session <= 2 * 1000**2 / 1024),
            )
        )
    if closed:
        best = max((c for c in closed if not c.variant), key=lambda c: c.rate)
        rows.append(
            (
                "closed loop over HTTP ≥ 1,000 decisions/s",
                f"{best.rate:,.0f} (`{best.learner}`, {best.clients} clients)",
                verdict(best.rate >= 1000),
            )
        )
    if bases:
        top = max(bases, key=lambda b: b.rate)
        rows.append(
            (
                "in one process (engine + durable store, no HTTP) ≥ 1,000 decisions/s",
                f"{top.rate:,.0f} (`{top.learner}`)",
                verdict(top.rate >= 1000),
            )
        )
    lines.append(table(("target", "measured", ""), rows, "lrl"))

    if "server" in profiles:
        lines.append("")
        lines.append(
            "py-spy over the server (all threads, 250 Hz) during a closed loop of the `paper` learner "
            f"with {max(c.clients for c in closed)} clients:"
        )
        lines.append("")
        lines.append("```")
        lines.append(profiles["server"])
        lines.append("```")
    if "baseline" in profiles:
        lines.append("")
        lines.append("pyinstrument over the in-process baseline (`paper`):")
        lines.append("")
        lines.append("```")
        lines.append(profiles["baseline"])
        lines.append("```")
    return "\n".join(lines)


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_cdf(paced: list[Paced], ctx: Context) -> Path:
    """CDF of the paced round trips and SSE deliveries."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for p, colour in zip(paced, ("#1f77b4", "#d62728", "#2ca02c", "#9467bd"), strict=False):
        for values, style, what in (
            (p.trace.latencies_ms, "-", "round trip"),
            (p.sse_ms, "--", "SSE delivery"),
        ):
            if not values:
                continue
            x = np.sort(values)
            ax.plot(
                x,
                np.arange(1, x.size + 1) / x.size,
                style,
                color=colour,
                label=f"{p.sessions} × {p.rate_hz:g}/s, {what}",
            )
    ax.set_xscale("log")
    ax.set_xlabel("ms")
    ax.set_ylabel("fraction of decisions")
    ax.axhline(0.99, color="k", lw=0.6, ls=":")
    ax.legend(fontsize=8)
    ax.set_title("Paced load: decision round trip and SSE delivery")
    fig.tight_layout()
    path = ctx.img("live-cdf")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_closed(closed: list[Closed], bases: list[Baseline], ctx: Context) -> Path:
    """Closed-loop decisions/s per learner and client count, beside the in-process baseline."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    closed = [c for c in closed if not c.variant]
    learners = list(dict.fromkeys(c.learner for c in closed))
    counts = sorted({c.clients for c in closed})
    width = 0.8 / (len(counts) + 1)
    for j, n in enumerate(counts):
        ys = [next((c.rate for c in closed if c.learner == name and c.clients == n), 0) for name in learners]
        ax.bar(
            np.arange(len(learners)) + j * width, ys, width, label=f"HTTP, {n} client{'s' if n > 1 else ''}"
        )
    base_by = {b.learner: b.rate for b in bases}
    ax.bar(
        np.arange(len(learners)) + len(counts) * width,
        [base_by.get(n, 0) for n in learners],
        width,
        label="in-process",
        color="#555555",
    )
    ax.set_xticks(np.arange(len(learners)) + width * len(counts) / 2, learners)
    ax.set_ylabel("decisions per second")
    ax.axhline(1000, color="k", lw=0.6, ls=":")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = ctx.img("live-closed")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> None:
    """Print the live section."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke run)")
    parser.add_argument("--no-profile", action="store_true")
    parser.add_argument("--img", type=Path, default=Context().img_dir)
    args = parser.parse_args(argv)
    print(run(Context(quick=args.quick, profile=not args.no_profile, img_dir=args.img)))


if __name__ == "__main__":
    main()
