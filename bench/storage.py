"""Storage benchmark: the commit cost per decision and the export of 60,000 steps.

    .venv/bin/python -m bench.storage                    # SQLite file in a temporary folder
    .venv/bin/python -m bench.storage --db postgresql+psycopg://postgres@127.0.0.1:5432/test

1. Commit cost: ``Store.append_step`` for each of ``--decisions`` steps of one live session
   (proposal id, times, counters and the cleared pending proposal: the web app's unit of work per
   decision), each its own durable transaction. The records are computed beforehand, so only the
   storage is timed. Reported: median, p99, mean, max; on SQLite also a bare ``sqlite3`` one-row
   commit with the same pragmas, the floor that the fsync sets.
2. Export: ``--export-steps`` steps (sessions of 1,000 steps, stored with ``append_steps``)
   written by ``write_export`` in each format: wall time and file size.
3. ``--retrain``: the paper's "generic strategy from earlier children": supervised sessions on the
   ``high`` and ``asymmetric`` children are stored, a learner is retrained on their decisions, and
   a new ``low`` child is supervised for 100 steps starting from it or from scratch (20 seeds);
   reported: interventions in those 100 steps.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import tempfile
import time
from dataclasses import replace
from datetime import UTC, datetime, timedelta
from pathlib import Path

from sqlalchemy import event

from app.domain import SessionSpec
from app.engine import run
from app.learner import make_learner
from app.sessions.coaching import expert_action
from app.sessions.export import FORMATS, select_sessions, write_export
from app.sim import ChildEnv
from app.store import Store, open_database
from app.supervisor import ScriptedSupervisor


def _records(steps: int, seed: int) -> list:
    return run(ChildEnv("high"), make_learner("random", seed=seed), ScriptedSupervisor(), steps, seed)


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def bench_commits(store: Store, decisions: int) -> dict[str, float]:
    """Milliseconds per ``append_step`` (one durable transaction per decision)."""
    records = _records(decisions, seed=0)
    info = store.create_session(SessionSpec(name="bench-commit", learner="random", seed=0))
    t0 = datetime.now(UTC)
    times: list[float] = []
    for i, record in enumerate(records):
        proposed = t0 + timedelta(seconds=3 * i)
        timed = replace(
            record,
            proposal_id=f"p{i}",
            proposed_at=proposed,
            deadline=proposed + timedelta(seconds=3),
            decided_at=proposed + timedelta(seconds=1),
        )
        expert = expert_action(record.state, info.spec)  # the live layer's part, not the commit's
        start = time.perf_counter()
        store.append_step(info.id, timed, expert=expert)
        times.append((time.perf_counter() - start) * 1000)
    return {
        "median": statistics.median(times),
        "p99": _percentile(times, 0.99),
        "mean": statistics.fmean(times),
        "max": max(times),
    }


def bench_raw_sqlite(folder: Path, commits: int, synchronous: str) -> dict[str, float]:
    """Milliseconds per one-row commit with the bare sqlite3 driver: the floor (the fsync)."""
    import sqlite3

    conn = sqlite3.connect(folder / "raw.db", isolation_level=None)
    conn.execute("PRAGMA journal_mode = WAL")
    conn.execute(f"PRAGMA synchronous = {synchronous}")
    conn.execute("CREATE TABLE t (id INTEGER PRIMARY KEY, x REAL)")
    times = []
    for i in range(commits):
        start = time.perf_counter()
        conn.execute("BEGIN IMMEDIATE")
        conn.execute("INSERT INTO t (x) VALUES (?)", (float(i),))
        conn.execute("COMMIT")
        times.append((time.perf_counter() - start) * 1000)
    conn.close()
    return {"median": statistics.median(times), "p99": _percentile(times, 0.99)}


def bench_export(store: Store, steps: int, folder: Path) -> dict[str, tuple[float, int]]:
    """Seconds and bytes per format for ``steps`` stored steps."""
    per_session = 1000
    for s in range(max(1, steps // per_session)):
        info = store.create_session(SessionSpec(name=f"bench-export-{s}", learner="random", seed=s))
        store.append_steps(info.id, _records(min(per_session, steps - s * per_session), seed=s))
    sessions = select_sessions(store, [], learner="random")
    sessions = [s for s in sessions if s.name.startswith("bench-export-")]
    results = {}
    for fmt in FORMATS:
        out = folder / fmt / f"steps.{fmt}"
        start = time.perf_counter()
        result = write_export(store, sessions, fmt, out)
        elapsed = time.perf_counter() - start
        assert result.rows == steps, (result.rows, steps)
        results[fmt] = (elapsed, out.stat().st_size)
    return results


def bench_retrain(
    store: Store, folder: Path, *, learner: str, seeds: int = 20, teach_seeds: int = 5, teach_steps: int = 500
) -> dict[str, list[int]]:
    """Interventions of a new ``low`` child in its first 100 steps: pretrained vs from scratch."""
    from app.sessions.build import build_interaction
    from app.sessions.model_files import save_model
    from app.sessions.retrain import train, training_data

    taught = []
    for profile in ("high", "asymmetric"):
        for seed in range(teach_seeds):
            spec = SessionSpec(
                name=f"bench-teach-{profile}-{seed}",
                profile=profile,
                learner=learner,
                seed=1000 + seed,
                supervisor_kind="script",
            )
            assert spec.motivation_threshold is not None and spec.engagement_threshold is not None
            sup = ScriptedSupervisor(spec.motivation_threshold, spec.engagement_threshold)
            interaction = build_interaction(spec)
            info = store.create_session(spec)
            store.append_steps(info.id, [interaction.step(sup) for _ in range(teach_steps)])
            taught.append(store.get_session(info.id))
    model = train(training_data(store, taught), learner=learner, epochs=1, seed=0)
    path = save_model(model, folder / f"{learner}-generic.pt", metadata={"bench": "retrain"})

    low = ScriptedSupervisor(0.9, 0.9)
    result: dict[str, list[int]] = {"scratch": [], "pretrained": []}
    for seed in range(seeds):
        for kind, pretrained in (("scratch", None), ("pretrained", str(path))):
            spec = SessionSpec(
                name=f"bench-low-{kind}-{seed}",
                profile="low",
                learner=learner,
                seed=seed,
                pretrained=pretrained,
                supervisor_kind="script",
            )
            interaction = build_interaction(spec)
            result[kind].append(sum(interaction.step(low).intervened for _ in range(100)))
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.storage", description=__doc__.splitlines()[0])
    parser.add_argument("--db", help="database URL (default: a SQLite file in a temporary folder)")
    parser.add_argument("--decisions", type=int, default=2000)
    parser.add_argument("--export-steps", type=int, default=60_000)
    parser.add_argument("--no-export", action="store_true")
    parser.add_argument("--retrain", action="store_true", help="also measure pretrained vs scratch on low")
    parser.add_argument("--learners", default="paper,sparc", help="learners for --retrain")
    parser.add_argument(
        "--synchronous",
        choices=["FULL", "NORMAL"],
        default="FULL",
        help="SQLite only: NORMAL shows what the fsync costs (the app always uses FULL)",
    )
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="sparc-bench-") as tmp:
        url = args.db or f"sqlite:///{Path(tmp) / 'bench.db'}"
        db = open_database(url)
        if db.is_sqlite and args.synchronous != "FULL":
            pragma = f"PRAGMA synchronous={args.synchronous}"
            event.listen(db.engine, "connect", lambda c, _r: c.execute(pragma))
        db.upgrade()
        store = Store(db)
        print(f"machine: {platform.machine()} {platform.processor() or ''} {platform.platform()}")
        sync = f" (synchronous={args.synchronous})" if db.is_sqlite else ""
        print(f"database: {db.url.render_as_string(hide_password=True)}{sync}")
        c = bench_commits(store, args.decisions)
        print(
            f"commit per decision ({args.decisions} append_step): median {c['median']:.3f} ms, "
            f"p99 {c['p99']:.3f} ms, mean {c['mean']:.3f} ms, max {c['max']:.3f} ms"
        )
        if db.is_sqlite:
            raw = bench_raw_sqlite(Path(tmp), args.decisions, args.synchronous)
            print(
                f"bare sqlite3 one-row commit (the floor): median {raw['median']:.3f} ms, "
                f"p99 {raw['p99']:.3f} ms"
            )
        if not args.no_export:
            for fmt, (seconds, size) in bench_export(store, args.export_steps, Path(tmp)).items():
                print(f"export {args.export_steps} steps as {fmt:7s}: {seconds:6.2f} s, {size / 1e6:7.2f} MB")
        if args.retrain:
            for learner in args.learners.split(","):
                r = bench_retrain(store, Path(tmp), learner=learner)
                for kind, values in r.items():
                    print(
                        f"retrain {learner:6s} low child, first 100 steps, {kind:10s}: interventions mean "
                        f"{statistics.fmean(values):5.1f} sd {statistics.stdev(values):4.1f} "
                        f"(min {min(values)}, max {max(values)}, {len(values)} seeds)"
                    )
        if args.db:
            for s in store.list_sessions():
                if s.name.startswith("bench-"):
                    store.delete_session(s.id)
        store.close()


if __name__ == "__main__":
    main()
