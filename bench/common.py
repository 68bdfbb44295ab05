"""What every benchmark shares: the machine, timing and percentiles, tables, a process pool, profiles.

Figures in ``docs/benchmarks.md`` are measured by these helpers in the run that writes them.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

CHROMIUM = "/usr/bin/chromium"
# Flags from FINDINGS.md: the background-networking ones matter on a closed network.
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]

T = TypeVar("T")
R = TypeVar("R")

ROOT = Path(__file__).resolve().parent.parent


# -- the run's settings ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Context:
    """What a benchmark section is told by ``python -m bench``."""

    quick: bool = False
    """Tiny sizes: checks that the code runs, measures nothing worth writing down."""
    img_dir: Path = ROOT / "docs" / "img"
    """Where the section's PNGs go (``bench-*.png``)."""
    jobs: int | None = None
    """Worker processes for independent runs (default: one per core)."""
    profile: bool = True
    """Run pyinstrument over a representative slice and put its top frames in the report."""
    seeds: int | None = None
    """Seeds per scenario for the learners part (``--seeds``; default 20, quick 2)."""

    @property
    def n_jobs(self) -> int:
        """The worker count to use."""
        return self.jobs if self.jobs is not None else cores()

    def img(self, name: str) -> Path:
        """The path of one figure, ``bench-<name>.png``, its folder created."""
        self.img_dir.mkdir(parents=True, exist_ok=True)
        return self.img_dir / f"bench-{name}.png"


# -- the machine -------------------------------------------------------------------------------


def cores() -> int:
    """Cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1  # pragma: no cover - not on Linux


def cpu_model() -> str:
    """The CPU's model name from ``/proc/cpuinfo`` (``unknown`` elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def memory_total_mb() -> float | None:
    """Physical memory in MiB (``/proc/meminfo``)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def git_commit() -> str:
    """The checked-out commit, with ``+dirty`` when the tree has changes."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def machine_info() -> dict[str, str]:
    """The facts that make a figure comparable: cores, CPU, memory, Python, torch, numpy."""
    import torch

    mem = memory_total_mb()
    return {
        "nproc": str(cores()),
        "cpu": cpu_model(),
        "memory": f"{mem / 1024:.1f} GiB" if mem else "unknown",
        "os": f"{platform.system()} {platform.release()}",
        "python": sys.version.split()[0],
        "torch": torch.__version__,
        "numpy": np.__version__,
        "commit": git_commit(),
    }


def rss_kib(pid: int) -> int:
    """A process's resident set size in KiB (``VmRSS`` of ``/proc/<pid>/status``)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for process {pid}")


# -- timing ------------------------------------------------------------------------------------


def timed(fn: Callable[[], T]) -> tuple[T, float]:
    """``fn()`` and its wall time in seconds."""
    start = time.perf_counter()
    value = fn()
    return value, time.perf_counter() - start


def best_of(fn: Callable[[], Any], repeats: int) -> tuple[float, list[float]]:
    """The median wall time of ``repeats`` calls (s) and every time, to show the spread."""
    times = [timed(fn)[1] for _ in range(max(1, repeats))]
    return float(np.median(times)), times


def host_probe_ms() -> float:
    """The host's speed just now: the best of 5 runs of a fixed pure-Python loop, in ms.

    The machines are shared virtual ones whose speed moves by half within minutes (``docs/
    benchmarks.md``): the same code's CPU per decision with it. Timed before and after each part of
    ``make bench``, it says how fast the host ran while the part was measured (lower is faster),
    so that two runs' figures can be read against each other.
    """

    def loop() -> None:
        items: dict[int, float] = {}
        total = 0.0
        for i in range(200_000):
            items[i & 1023] = total
            total += i * 0.5 - items.get(i & 511, 0.0) * 1e-9
        if total != total:  # NaN: never; keeps the loop's work from being optimised away
            raise AssertionError

    return 1000 * min(timed(loop)[1] for _ in range(5))


def cpu_ticks() -> tuple[int, int]:
    """The host's CPU time so far as (stolen, all), in clock ticks (``/proc/stat``; (0, 0) off Linux).

    Stolen time is time the hypervisor gave this virtual machine's CPUs to another guest: a part
    of ``make bench`` that lost a tenth of the machine that way measured a slower machine, whatever
    the host probe read before and after it.
    """
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
    except OSError:
        return 0, 0
    ticks = [int(f) for f in fields[1:9]]  # user nice system idle iowait irq softirq steal
    return ticks[7], sum(ticks)


def stolen_percent(before: tuple[int, int], after: tuple[int, int]) -> float | None:
    """The share of the machine's CPU time stolen between two :func:`cpu_ticks` (None: unknown)."""
    total = after[1] - before[1]
    return None if total <= 0 else 100 * (after[0] - before[0]) / total


@dataclass(frozen=True, slots=True)
class Summary:
    """Percentiles of a sample of latencies (ms)."""

    n: int
    median: float
    p90: float
    p99: float
    max: float
    mean: float

    @classmethod
    def of(cls, values: Sequence[float] | np.ndarray) -> Summary:
        """The summary of ``values``; NaNs for an empty sample."""
        arr = np.asarray(values, dtype=float)
        if arr.size == 0:
            nan = float("nan")
            return cls(0, nan, nan, nan, nan, nan)
        p50, p90, p99 = np.percentile(arr, [50, 90, 99])
        return cls(int(arr.size), float(p50), float(p90), float(p99), float(arr.max()), float(arr.mean()))


# -- processes ---------------------------------------------------------------------------------


def pool_map(fn: Callable[[T], R], items: Sequence[T], *, jobs: int) -> Iterator[R]:
    """``map(fn, items)`` over worker processes (forkserver, torch imported once); in order."""
    if jobs <= 1 or len(items) <= 1:
        yield from map(fn, items)
        return
    ctx: Any
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["app.experiment", fn.__module__])
    else:  # pragma: no cover - not on Linux
        ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(items)), mp_context=ctx) as pool:
        yield from pool.map(fn, items, chunksize=max(1, len(items) // (jobs * 4)))


# -- reports -----------------------------------------------------------------------------------


def table(headers: Sequence[str], rows: Iterable[Sequence[Any]], align: str | None = None) -> str:
    """A Markdown table; ``align`` has one ``l`` or ``r`` per column (default: first left, rest right)."""
    align = align or "l" + "r" * (len(headers) - 1)
    lines = [
        "| " + " | ".join(headers) + " |",
        "|" + "|".join("---" if a == "l" else "---:" for a in align) + "|",
    ]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def fmt(value: float | None, digits: int = 1) -> str:
    """A number for a table: fixed digits, thousands separators, ``n/a`` for None or NaN."""
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "n/a"
    return f"{value:,.{digits}f}"


def pct(value: float | None, digits: int = 1) -> str:
    """A fraction as a percentage for a table."""
    if value is None or not np.isfinite(value):
        return "n/a"
    return f"{100 * value:.{digits}f}%"


def verdict(ok: bool) -> str:
    """The mark for a target met or missed."""
    return "met" if ok else "**missed**"


def profile_text(fn: Callable[[], Any], *, interval: float = 0.0005, limit: int = 28) -> str:
    """Run ``fn`` under pyinstrument; the top of its call tree as text (library frames hidden)."""
    from pyinstrument import Profiler

    profiler = Profiler(interval=interval)
    profiler.start()
    try:
        fn()
    finally:
        profiler.stop()
    text = profiler.output_text(unicode=False, color=False, show_all=False, short_mode=False)
    lines = [ln for ln in text.splitlines() if ln.strip()]
    # Skip pyinstrument's banner; keep the tree's first lines.
    start = next((i for i, ln in enumerate(lines) if ln.lstrip()[:1].isdigit()), 0)
    return "\n".join(lines[start : start + limit])


def available(names: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """The learners that can be built here, and why the others cannot."""
    from app.learner import make_learner

    ok, skipped = [], {}
    for name in names:
        try:
            make_learner(name, seed=0)
        except (ImportError, ValueError) as err:
            skipped[name] = f"{type(err).__name__}: {err}"
        else:
            ok.append(name)
    return ok, skipped


def provision(database_url: str, username: str = "bench", role: str = "researcher") -> str:
    """A migrated database with a user; returns a bearer token of theirs (the API needs one)."""
    import time as _time

    from app.accounts import AccountService
    from app.store import Store, open_database

    db = open_database(database_url)
    db.upgrade()
    store = Store(db)
    try:
        accounts = AccountService(store, now=_time.time)
        if accounts.accounts.user(username) is None:
            accounts.add_user(username, role)
        token, _info = accounts.create_token(username, "benchmark")
    finally:
        store.close()
    return token


def auth_headers() -> dict[str, str]:
    """The bearer header for ``SPARC_TOKEN`` (set by whoever started the server)."""
    token = os.environ.get("SPARC_TOKEN")
    return {} if not token else {"Authorization": f"Bearer {token}"}
