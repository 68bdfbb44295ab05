"""``python -m bench`` (``make bench``): every benchmark, written to ``docs/benchmarks.md``.

Options (``make bench BENCH_ARGS="..."``):

- ``--quick``: tiny sizes, a smoke run; it writes to a temporary folder unless ``--out`` is given,
  so it never replaces the measured figures.
- ``--only workload|headless|live|storage|roundtrip|assist|load|learners`` (repeatable): run only
  those sections; the others already in the file are kept as they are. ``storage`` and
  ``roundtrip`` are the storage and web engineers' own benchmarks, run as they are and quoted.
- ``--out FILE``: where the report goes (figures beside it, in ``img/``).
- ``--jobs N``: worker processes for the independent runs; ``--no-profile``: skip pyinstrument.
- ``--seeds N``: seeds per scenario of the ``learners`` part (default 20; the scikit-learn
  learners, much slower per decision, run on at most 5).

The generated parts of the report sit between ``<!-- bench:NAME -->`` markers; what is outside
them (the notes on what the numbers mean) is kept when the file is written again.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path

from bench.common import (
    ROOT,
    Context,
    cpu_ticks,
    git_commit,
    host_probe_ms,
    machine_info,
    stolen_percent,
    table,
)

SECTIONS: tuple[str, ...] = (
    "workload",
    "headless",
    "live",
    "storage",
    "roundtrip",
    "assist",
    "load",
    "learners",
)
TITLES = {
    "workload": "1. The supervisor's workload",
    "headless": "2. Headless speed",
    "live": "3. Live latency under load",
    "storage": "4. Storage on its own (`bench/storage.py`)",
    "roundtrip": "5. One scripted client's round trip (`bench/roundtrip.py`)",
    "assist": "6. Supervision that protects the supervisor's attention (`bench/assist.py`)",
    "load": "7. The live path at load (`bench/live_load.py`, issue 15)",
    "learners": "8. Every learner on every scenario (`bench/scenarios.py`)",
}
#: Benchmarks of other parts of the tree, run as they are and quoted: (module, full args, quick args).
EXTERNAL: dict[str, tuple[str, list[str], list[str]]] = {
    "storage": ("bench.storage", [], ["--decisions", "50", "--export-steps", "2000"]),
    "roundtrip": ("bench.roundtrip", [], ["--steps", "50"]),
}
DEFAULT_OUT = ROOT / "docs" / "benchmarks.md"

HEADER = """# Benchmarks

What the method is for (the supervisor's workload), how fast the loop runs without a server, and
what a live server costs under load. Everything between the `<!-- bench:... -->` markers is
written by `make bench` on the machine below (when and at which commit each part ran is in its
table); nothing is estimated. The notes after each part are written by hand from those figures.

```
make bench                                    # every part, about 8 minutes here; writes this file
make bench BENCH_ARGS="--only live"           # one part (workload, headless, live, storage, roundtrip,
                                              #   assist, load, learners)
make bench BENCH_ARGS="--quick"               # a smoke run at tiny sizes, written to /tmp/sparc-bench-quick/
.venv/bin/python -m bench.workload --seeds 5  # one part, printed (also bench.headless, bench.live)
```

*Host probe*: a fixed pure-Python loop timed (best of 5) before and after each part; this shared
virtual host's speed moves by half within minutes, and a part's figures move with it (lower is
faster; compare two runs' figures at their probes). *CPU stolen by the host*: the share of the
machine's CPU time that the hypervisor gave to other guests while the part ran (`/proc/stat`'s
steal); the probe's best of 5 misses a slow spell in the middle of a part, this does not.

The server profile uses py-spy (`.venv/bin/pip install py-spy`); without it that profile is skipped.
"""


def marker(name: str) -> tuple[str, str]:
    return f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"


def render(existing: str | None, bodies: dict[str, str]) -> str:
    """The report with ``bodies`` put between their markers; everything else of ``existing`` kept."""
    text = existing if existing and existing.strip() else _skeleton()
    for name, body in bodies.items():
        start, end = marker(name)
        block = f"{start}\n{body.strip()}\n{end}"
        pattern = re.compile(re.escape(start) + r".*?" + re.escape(end), re.S)
        if pattern.search(text):
            text = pattern.sub(lambda _m, b=block: b, text, count=1)
        else:
            text = text.rstrip() + f"\n\n## {TITLES.get(name, name)}\n\n{block}\n"
    return text


def _skeleton() -> str:
    parts = [HEADER, "## The machine", "", "\n".join(marker("machine")), ""]
    for name in SECTIONS:
        parts += [f"## {TITLES[name]}", "", "\n".join(marker(name)), ""]
    return "\n".join(parts)


Ran = dict[str, tuple[str, str, float, float, float | None, float | None, float | None]]
"""Per part: when it started (UTC), the commit it measured (printed while it runs, not written to
the report: a reference page carries no commit hashes; rows of older reports read back with it),
the load average before and after, the
host probe (``bench.common.host_probe_ms``) before and after, and the share of the machine's CPU
time stolen by the hypervisor while it ran (``bench.common.stolen_percent``); ``None`` in rows
from before each existed."""


def machine_section(ran: Ran) -> str:
    info = machine_info()
    info.pop("commit", None)  # per part below: parts may be measured at different commits
    text = table(("", ""), list(info.items()), "ll")
    if ran:
        text += "\n\n" + table(
            (
                "part",
                "measured (UTC)",
                "load average before → after (1 min)",
                "host probe before → after",
                "CPU stolen by the host",
            ),
            [
                (name, when, f"{a:.2f} → {b:.2f}", _probe(p, q), _stolen(st))
                for name, (when, _commit, a, b, p, q, st) in ran.items()
            ],
            "lllll",
        )
    return text


def _probe(before: float | None, after: float | None) -> str:
    return "–" if before is None or after is None else f"{before:.0f} → {after:.0f} ms"


def _stolen(percent: float | None) -> str:
    return "–" if percent is None else f"{percent:.1f} %"


def _external(name: str) -> Callable[[Context], str]:
    module, full, quick = EXTERNAL[name]

    def go(ctx: Context) -> str:
        args = [sys.executable, "-m", module, *(quick if ctx.quick else full)]
        proc = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=1800)
        if proc.returncode != 0:
            raise RuntimeError(f"{module} exited with {proc.returncode}: {proc.stderr.strip()[-500:]}")
        shown = " ".join([".venv/bin/python", *args[1:]])
        return f"`{shown}`, its output as printed:\n\n```\n{proc.stdout.strip()}\n```"

    return go


def _runner(name: str) -> Callable[[Context], str]:
    if name in EXTERNAL:
        return _external(name)
    if name == "workload":
        from bench import workload

        return workload.run
    if name == "headless":
        from bench import headless

        return headless.run
    if name == "assist":
        from bench import assist

        return assist.run
    if name == "load":
        from bench import live_load

        return live_load.run
    if name == "learners":
        from bench import scenarios

        return scenarios.run
    from bench import live

    return live.run


def main(argv: Sequence[str] | None = None) -> int:
    """Run the chosen sections and write the report; the exit code is 0 unless a section failed."""
    parser = argparse.ArgumentParser(
        prog="python -m bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="tiny sizes; writes to a temporary folder")
    parser.add_argument("--only", action="append", choices=SECTIONS, help="run only this section (repeat)")
    parser.add_argument("--out", type=Path, help=f"report file (default {DEFAULT_OUT.relative_to(ROOT)})")
    parser.add_argument("--jobs", type=int, help="worker processes (default: one per core)")
    parser.add_argument("--no-profile", action="store_true", help="skip the pyinstrument profiles")
    parser.add_argument("--seeds", type=int, help="seeds per scenario of the learners part (default 20)")
    args = parser.parse_args(argv)

    out: Path = args.out or (
        Path(tempfile.gettempdir()) / "sparc-bench-quick" / "benchmarks.md" if args.quick else DEFAULT_OUT
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.seeds is not None and args.seeds < 2:
        parser.error(f"--seeds must be at least 2, got {args.seeds}")
    ctx = Context(
        quick=args.quick,
        img_dir=out.parent / "img",
        jobs=args.jobs,
        profile=not args.no_profile,
        seeds=args.seeds,
    )
    chosen = [s for s in SECTIONS if not args.only or s in args.only]

    bodies: dict[str, str] = {}
    ran: Ran = {}
    failed = False
    for name in chosen:
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        load_before, probe_before = os.getloadavg()[0], host_probe_ms()
        when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M")
        commit = git_commit()
        print(f"bench: {name} measures commit {commit}", file=sys.stderr, flush=True)
        started, ticks = time.perf_counter(), cpu_ticks()
        try:
            body = _runner(name)(ctx)
        except Exception as exc:  # a failed section is reported in the file, the others still run
            failed = True
            body = f"**Not measured: this part failed** (`{type(exc).__name__}: {exc}`)."
            import traceback

            traceback.print_exc()
        elapsed = time.perf_counter() - started
        stolen = stolen_percent(ticks, cpu_ticks())
        ran[name] = (when, commit, load_before, os.getloadavg()[0], probe_before, host_probe_ms(), stolen)
        bodies[name] = body + f"\n\n<sub>This part took {elapsed:.0f} s to measure.</sub>"
        print(f"bench: {name} done in {elapsed:.0f} s", file=sys.stderr, flush=True)

    existing = out.read_text() if out.exists() else None
    previous = previous_runs(existing)
    previous.update(ran)
    bodies["machine"] = machine_section(previous)
    text = render(existing, bodies)
    if args.quick:
        text = text.replace(HEADER, HEADER + "\n**A quick run: tiny sizes, the figures mean nothing.**\n", 1)
    out.write_text(text)
    print(f"bench: wrote {out}", file=sys.stderr)
    return 1 if failed else 0


def previous_runs(existing: str | None) -> Ran:
    """The when/commit/load rows of parts measured earlier (kept when only some parts rerun)."""
    found: Ran = {}
    if not existing:
        return found
    row = (
        r"^\| (\w+) \| ([\d-]+ [\d:]+) \|(?: `([^`]*)` \|)? ([\d.]+) → ([\d.]+) \|"
        r"(?: (?:–|(\d+) → (\d+) ms) \|)?(?: (?:–|([\d.]+) %) \|)?$"
    )
    for m in re.finditer(row, existing, re.M):
        probe = (None, None) if m.group(6) is None else (float(m.group(6)), float(m.group(7)))
        stolen = None if m.group(8) is None else float(m.group(8))
        found[m.group(1)] = (
            m.group(2),
            m.group(3) or "",
            float(m.group(4)),
            float(m.group(5)),
            *probe,
            stolen,
        )
    return found


if __name__ == "__main__":
    sys.exit(main())
