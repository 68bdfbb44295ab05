"""The garbage collector's pauses in the live server, with the heap frozen at startup and without.

    .venv/bin/python -m bench.gc_pauses [--rounds 2] [--sessions 200] [--hz 1] [--seconds 20]

Each round runs the paced load of ``bench.live_load`` (``sessions`` sessions each decided ``hz``
times a second by 4 client processes, ``sparc``) against a fresh ``sparc serve`` twice, once with
``SPARC_FREEZE_HEAP=true`` (the default) and once ``false``, alternating. The server runs with a
``gc.callbacks`` hook that logs every collection: its generation, its wall time and the CPU time
of the thread it ran on (the wall time includes waiting for a core on a shared machine; the CPU
time does not). The figures: the full (generation 2) collections during the load, their largest
and median pause, and the decisions' p99 of the same run.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from bench.common import git_commit, machine_info
from bench.live import Server, create_sessions, warm_up
from bench.live_load import Scenario, paced, percentiles

PROBED_SERVER = """
import gc, os, sys, time
log = open(os.environ["SPARC_GC_LOG"], "a", buffering=1)
started = {}
def probe(phase, info):
    if phase == "start":
        started["wall"], started["cpu"] = time.perf_counter(), time.thread_time()
    else:
        wall = (time.perf_counter() - started["wall"]) * 1000
        cpu = (time.thread_time() - started["cpu"]) * 1000
        log.write(f"{time.time():.3f} {info['generation']} {wall:.2f} {cpu:.2f}\\n")
gc.callbacks.append(probe)
from app.cli import main
sys.exit(main(["serve"]))
"""
"""``sparc serve`` with a hook that logs each collection to ``SPARC_GC_LOG``."""


def run_once(folder: Path, *, freeze: bool, sc: Scenario) -> dict[str, float]:
    """One paced load on a fresh server; the full collections during the load and the p99."""
    log = folder / "gc.log"
    env = {"SPARC_FREEZE_HEAP": "true" if freeze else "false", "SPARC_GC_LOG": str(log)}
    with Server(folder, command=[sys.executable, "-c", PROBED_SERVER], env=env) as server:
        warm_up(server, [sc.learner])
        sessions = asyncio.run(create_sessions(server.url, sc.n, sc.learner, seed=7))
        start = time.time()  # the log's clock: the collections from here on are the load's
        trace = paced(server, sessions, sc)
    full = [
        (float(wall), float(cpu))
        for when, gen, wall, cpu in (line.split() for line in log.read_text().splitlines())
        if gen == "2" and float(when) >= start
    ]
    walls, cpus = [w for w, _ in full] or [0.0], [c for _, c in full] or [0.0]
    return {
        "full": len(full),
        "max_wall": max(walls),
        "median_wall": statistics.median(walls),
        "max_cpu": max(cpus),
        "median_cpu": statistics.median(cpus),
        "p99": percentiles(trace.latencies_ms)["p99"],
        "decisions": len(trace.latencies_ms),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--sessions", type=int, default=200)
    parser.add_argument("--hz", type=float, default=1.0)
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.sessions < 1 or args.hz <= 0 or args.seconds <= 0:
        parser.error("--rounds and --sessions must be positive integers, --hz and --seconds positive")
    sc = Scenario("gc", "sparc", args.sessions, args.hz, args.seconds, 4)
    info = machine_info()
    print(f"machine: {info.get('cpu', '?')}, {info.get('nproc', '?')} cores; commit {git_commit()}")
    print(f"{args.sessions} sessions × {args.hz:g}/s for {args.seconds:g} s, sparc, 4 client processes")
    print(
        "| heap | round | full collections | largest pause (wall / CPU) | median pause (wall / CPU) "
        "| decisions | p99 |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory(prefix="sparc-gc-") as tmp:
        for r in range(args.rounds):
            for freeze in (False, True):
                folder = Path(tmp) / f"r{r}-{freeze}"
                folder.mkdir()
                f = run_once(folder, freeze=freeze, sc=sc)
                print(
                    f"| {'frozen' if freeze else 'as Python leaves it'} | {r + 1} | {f['full']:.0f} "
                    f"| {f['max_wall']:.1f} / {f['max_cpu']:.1f} ms | {f['median_wall']:.1f} / "
                    f"{f['median_cpu']:.1f} ms | {f['decisions']:.0f} | {f['p99']:.1f} ms |",
                    flush=True,
                )
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
