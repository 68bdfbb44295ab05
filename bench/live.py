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
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bench.common import ROOT, Context, Summary, fmt, profile_text, rss_kib, table, verdict

ACTIONS = ("encouragement", "waving", "proposition")
PROFILES = ("high", "asymmetric", "low")
CLK_TCK = os.sysconf("SC_CLK_TCK")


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

    def __init__(self, folder: Path, *, command: Sequence[str] | None = None) -> None:
        self.folder = folder
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.database_url = f"sqlite:///{folder / 'sparc.db'}"
        script = Path(sys.executable).with_name("sparc")
        self.command = list(command or ([str(script)] if script.exists() else [sys.executable, "-m", "app"]))
        self.command += ["serve"] if command is None else []
        self.proc: subprocess.Popen[bytes] | None = None
        self.log = folder / "server.log"

    def __enter__(self) -> Server:
        env = os.environ.copy()
        env.update(
            SPARC_DATABASE_URL=self.database_url,
            SPARC_HOST="127.0.0.1",
            SPARC_PORT=str(self.port),
            SPARC_COUNTDOWN_S="null",
        )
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
                if httpx.get(self.url + "/api/sessions", timeout=1.0).status_code == 200:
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


# ---------------------------------------------------------------------------------------------
# Scripted supervisors over HTTP
# ---------------------------------------------------------------------------------------------


def rule(state: dict[str, float], child: dict[str, float]) -> str:
    """The paper's scripted supervisor on the proposal's state, with the child's own thresholds."""
    if state["motivation"] < child["motivation_threshold"]:
        return "encouragement"
    if state["engagement"] < child["engagement_threshold"]:
        return "waving"
    return "proposition"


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
    return httpx.AsyncClient(base_url=url, limits=limits, timeout=httpx.Timeout(30.0))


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


async def _decide(client: Any, live: Live, trace: Trace) -> None:
    p = live.proposal
    body = {"proposal_id": p["proposal_id"], "action": rule(p["state"], live.child)}
    t0 = time.perf_counter()
    try:
        r = await client.post(f"/api/sessions/{live.id}/decisions", json=body)
    except Exception as exc:  # timeouts, refused connections: all errors of the run
        trace.error(f"{type(exc).__name__}: {exc}")
        await asyncio.sleep(0.05)
        return
    t1 = time.perf_counter()
    if r.status_code != 200:
        trace.error(f"HTTP {r.status_code}: {r.text[:200]}")
        got = await client.get(f"/api/sessions/{live.id}/proposal")
        if got.status_code == 200:
            live.proposal = got.json()
        return
    trace.latencies_ms.append((t1 - t0) * 1000)
    trace.decisions += 1
    nxt = r.json()["next_proposal"]
    trace.sent[nxt["proposal_id"]] = t0
    live.proposal = nxt


async def paced_load(
    url: str, sessions: list[Live], rate_hz: float, duration_s: float, *, seed: int
) -> Trace:
    """Every session decides ``rate_hz`` times a second for ``duration_s``, each with a random phase."""
    trace = Trace()
    period = 1.0 / rate_hz
    rng = random.Random(seed)
    async with _client(url, len(sessions) + 4) as client:
        loop = asyncio.get_running_loop()
        end = loop.time() + duration_s

        async def supervise(live: Live) -> None:
            due = loop.time() + rng.uniform(0, period)
            while True:
                await asyncio.sleep(max(0.0, due - loop.time()))
                if loop.time() >= end:
                    return
                await _decide(client, live, trace)
                due += period
                if due < loop.time():  # fell behind: keep the rate, drop the missed slots
                    due = loop.time()

        await asyncio.gather(*(supervise(s) for s in sessions))
    return trace


async def closed_loop(url: str, sessions: list[Live], duration_s: float) -> tuple[Trace, float]:
    """Each session's client decides again as soon as its answer arrives; ``(trace, elapsed s)``."""
    trace = Trace()
    async with _client(url, len(sessions) + 2) as client:
        for live in sessions:  # open the connections before the clock starts
            await _decide(client, live, Trace())
        loop = asyncio.get_running_loop()
        start = loop.time()
        end = start + duration_s

        async def supervise(live: Live) -> None:
            while loop.time() < end:
                await _decide(client, live, trace)

        await asyncio.gather(*(supervise(s) for s in sessions))
        elapsed = loop.time() - start
    return trace, elapsed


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
        base_url=url, timeout=httpx.Timeout(None), limits=httpx.Limits(max_connections=len(ids) + 2)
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
    """Decisions per second in this process, with the server's writes or with one commit."""

    learner: str
    decisions: int
    rate: float
    """With ``append_step`` and ``set_pending``, the two commits the live layer makes per decision."""
    latency: Summary
    rate_one_commit: float
    """With ``append_step`` only: one commit per decision."""


def baseline(learner: str, decisions: int, folder: Path) -> Baseline:
    """Propose, decide by the rule, commit the step, propose the next and commit it as pending."""
    import torch

    from app.store import SessionSpec, Store, open_database, start_session
    from app.supervisor import ScriptedSupervisor

    torch.set_num_threads(1)
    results: dict[bool, tuple[float, list[float]]] = {}
    for with_pending in (True, False):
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
            store.append_step(
                info.id,
                record,
                proposal_id=f"{info.id}:{record.step}",
                proposed_at=proposed_at,
                deadline=None,
                decided_at=datetime.now(UTC),
            )
            interaction.propose()
            if with_pending:
                store.set_pending(
                    info.id,
                    proposal_id=f"{info.id}:{interaction.step_index}",
                    step=interaction.step_index,
                    proposed_at=datetime.now(UTC),
                    deadline=None,
                )
            lat.append((time.perf_counter() - t0) * 1000)
        results[with_pending] = (decisions / (time.perf_counter() - start), lat)
        db.dispose()
    rate, lat = results[True]
    return Baseline(learner, decisions, rate, Summary.of(lat), results[False][0])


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
        trace = asyncio.run(paced_load(server.url, sessions, rate_hz, duration_s, seed=seed))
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

    @property
    def rate(self) -> float:
        """Decisions per second."""
        return self.decisions / self.elapsed_s


def run_closed(server: Server, learner: str, clients: int, duration_s: float, *, seed: int) -> Closed:
    """``clients`` sessions, each decided again as soon as its answer arrives."""
    sessions = asyncio.run(create_sessions(server.url, clients, learner, seed=seed))
    cpu0 = server.cpu_s()
    trace, elapsed = asyncio.run(closed_loop(server.url, sessions, duration_s))
    cpu = server.cpu_s() - cpu0
    return Closed(
        learner, clients, trace.decisions, elapsed, Summary.of(trace.latencies_ms), trace.errors, cpu
    )


def _warm_up(server: Server, learners: Sequence[str]) -> None:
    # The first session of each learner imports and builds it; keep that out of the figures.
    async def go() -> None:
        for name in learners:
            sessions = await create_sessions(server.url, 1, name, seed=999)
            async with _client(server.url, 2) as client:
                for _ in range(20):
                    await _decide(client, sessions[0], Trace())

    asyncio.run(go())


def available(names: Sequence[str]) -> list[str]:
    """The learners that can be built here."""
    from app.learner import make_learner

    ok = []
    for name in names:
        try:
            make_learner(name, seed=0)
        except (ImportError, ValueError):
            continue
        ok.append(name)
    return ok


def run(ctx: Context) -> str:
    """Measure and return the live section."""
    if ctx.quick:
        paced_plan = [(5, 4.0, 2.0), (10, 1.0, 2.0)]
        clients_plan, closed_s, base_n, sample = (1, 2), 1.5, 40, 3
    else:
        paced_plan = [(50, 4.0, 25.0), (200, 1.0, 25.0)]
        clients_plan, closed_s, base_n, sample = (1, 4, 16), 8.0, 1000, 10
    learner = _learner_for_paced()
    learners = available(("paper", "sparc", "random"))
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
                _warm_up(server, [learner])
                paced.append(run_paced(server, n, hz, secs, learner, sample=sample, seed=100 * i))
        sub = folder / "closed"
        sub.mkdir()
        with Server(sub) as server:
            _warm_up(server, learners)
            for name in learners:
                for c in clients_plan:
                    closed.append(run_closed(server, name, c, closed_s, seed=1000 + c))
        for name in learners:
            bases.append(baseline(name, base_n, folder))
        if ctx.profile:
            profiles["paper"] = profile_text(lambda: baseline("paper", base_n // 2, folder), limit=40)
    return report(ctx, paced, closed, bases, profiles)


def report(
    ctx: Context, paced: list[Paced], closed: list[Closed], bases: list[Baseline], profiles: dict[str, str]
) -> str:
    """The live section (Markdown), its figures written."""
    lines: list[str] = []
    lines.append(
        "`sparc serve` as a subprocess (`SPARC_DATABASE_URL` a fresh SQLite file in a temporary folder, "
        "WAL, `synchronous=FULL`; a free loopback port), one server per scenario. The load comes from "
        "this process (asyncio, `httpx.AsyncClient`, one keep-alive connection per session); the SSE "
        "clients run in a process of their own. Sessions have no countdown (`countdown_s: null`), "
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
                f"`{c.learner}`",
                str(c.clients),
                fmt(c.rate, 0),
                f"{c.latency.median:.1f}",
                f"{c.latency.p99:.1f}",
                str(c.errors),
                f"{c.server_cpu_s / max(1, c.decisions) * 1000:.2f}",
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
                "in-process ÷ HTTP",
            ),
            rows,
        )
    )
    lines.append("")
    lines.append(
        "The in-process baseline: the same decisions (propose, the rule, `Interaction.decide`, "
        "`Store.append_step`, the next proposal and `Store.set_pending`: the two commits the live "
        "layer makes per decision) on a SQLite file with the store's durable settings, one session:"
    )
    lines.append("")
    rows = [
        (
            f"`{b.learner}`",
            fmt(b.decisions, 0),
            fmt(b.rate, 0),
            f"{b.latency.median:.2f}",
            f"{b.latency.p99:.2f}",
            fmt(b.rate_one_commit, 0),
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
                "decisions/s, one commit (no set_pending)",
            ),
            rows,
        )
    )
    lines.append("")
    lines.append(f"![closed loop](img/{figure_closed(closed, bases, ctx).name})")

    lines.append("")
    lines.append("Targets:")
    lines.append("")
    rows = []
    for p in paced:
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
        best = max(closed, key=lambda c: c.rate)
        rows.append(
            (
                "closed loop ≥ 1,000 decisions/s",
                f"{best.rate:,.0f} (`{best.learner}`, {best.clients} clients)",
                verdict(best.rate >= 1000),
            )
        )
    lines.append(table(("target", "measured", ""), rows, "lrl"))

    if profiles:
        for name, text in profiles.items():
            lines.append("")
            lines.append(f"pyinstrument over the in-process baseline (`{name}`):")
            lines.append("")
            lines.append("```")
            lines.append(text)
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
