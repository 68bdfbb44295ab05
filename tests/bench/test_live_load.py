"""bench.live_load: how a py-spy record becomes the CPU split, and tiny loads on real servers."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.live_load import (
    CLOSED_TARGETS,
    FULL,
    HUMAN_PACE,
    PACED_TARGETS,
    QUICK,
    Result,
    Scenario,
    cpu_parts,
    markdown,
    part_of,
    run_scenario,
    split_of,
    targets,
)

LOOP = "_run_module_as_main (<frozen runpy>:198);Runner.run (asyncio/runners.py:118)"
WORKER = "Thread._bootstrap (threading.py:1002);WorkerThread.run (anyio/_backends/_asyncio.py:1124)"
DECIDE = f"{WORKER};decide (app/web/api.py:120);LiveService._execute (app/live/service.py:322)"


def test_a_sample_goes_to_its_innermost_part() -> None:
    assert part_of([*DECIDE.split(";"), "SparcLearner._update (app/learner/sparc.py:470)"]) == "learner"
    assert part_of([*DECIDE.split(";"), "Store.append_step (app/store/repository.py:204)"]) == "storage"
    assert part_of([*DECIDE.split(";"), "DecisionOut.of (app/web/schemas.py:338)"]) == "serialisation"
    assert part_of(WORKER.split(";")) == "HTTP stack"
    assert part_of(["Thread._bootstrap (threading.py:1002)", "f (app/live/session.py:1)"]) == "rest"


def test_the_split_leaves_out_waits_and_the_event_loop(tmp_path: Path) -> None:
    record = tmp_path / "spy.txt"
    record.write_text(
        f"{DECIDE};SparcLearner._update (app/learner/sparc.py:470) 3\n"
        f"{DECIDE};Store.append_step (app/store/repository.py:204) 1\n"
        f"{DECIDE};Future.result (concurrent/futures/_base.py:451) 50\n"  # waiting for the commit
        f"{LOOP} 40\n"  # the event loop's thread: measured on its own
    )
    shares = split_of(record)
    assert shares["learner"] == pytest.approx(0.75) and shares["storage"] == pytest.approx(0.25)
    assert sum(shares.values()) == pytest.approx(1.0)
    parts = cpu_parts(5.0, 3.0, shares)  # 5 ms per decision, 3 of them the loop's
    assert parts["HTTP stack"] == pytest.approx(3.0) and parts["learner"] == pytest.approx(1.5)
    assert sum(parts.values()) == pytest.approx(5.0)


@pytest.mark.slow
def test_a_quick_paced_load_on_a_real_server(tmp_path: Path) -> None:
    result = run_scenario(QUICK[0], tmp_path, split=False)
    assert result.errors == 0 and result.decisions > 0
    assert result.rtt["n"] == result.decisions and result.server_cpu_ms_per_decision > 0
    assert result.sse["n"] > 0  # the followed sessions' proposals arrived by SSE
    assert "sparc 5 × 4/s" in markdown([result])


@pytest.mark.slow
def test_a_closed_loop_over_two_server_processes_on_one_sqlite_file(tmp_path: Path) -> None:
    scenario = Scenario(
        "closed loop, 2 clients, random, 2 server processes", "random", 2, 0.0, 1.5, 1, True, 2
    )
    result = run_scenario(scenario, tmp_path, split=False)
    # Each client drove the sessions it created at its own server, and none was refused.
    assert result.errors == 0 and result.decisions > 20
    assert result.rtt["n"] == result.decisions and result.server_cpu_ms_per_decision > 0
    assert "2 server processes (" in markdown([result])


def _result(
    name: str, *, p99: float = 5.0, sse_p99: float | None = 6.0, errors: int = 0, rate: float = 0.0
) -> Result:
    rtt = {"n": 100, "p50": 1.0, "p90": 2.0, "p99": p99, "max": p99}
    sse: dict[str, float] = (
        {"n": 0} if sse_p99 is None else {"n": 10, "p50": 1.0, "p90": 2.0, "p99": sse_p99, "max": sse_p99}
    )
    decisions = int(rate * 8) if rate else 100
    return Result(name, decisions, errors, [], 8.0 if rate else 25.0, rtt, sse, 1.0)


def test_every_target_names_a_load_of_the_full_run() -> None:
    names = {s.name for s in FULL}
    assert {name for name, *_ in PACED_TARGETS} | {name for name, _ in CLOSED_TARGETS} <= names


def test_the_targets_judge_each_bound_and_leave_out_loads_that_did_not_run() -> None:
    human = HUMAN_PACE.name
    results = [
        _result(human, p99=49.9, sse_p99=100.5),
        _result("closed loop, 4 clients, sparc", sse_p99=None, rate=299.0),
    ]
    rows = {
        line.split(" | ")[0].lstrip("| "): line.rsplit(" | ", 1)[1].rstrip(" |")
        for line in targets(results).splitlines()
        if line.startswith("| ") and "target" not in line
    }
    assert rows == {
        f"{human}: p99 ≤ 50 ms, no errors": "met",
        f"{human}: SSE p99 ≤ 100 ms": "**missed**",
        "closed loop, 4 clients, sparc: ≥ 300 decisions/s, no errors": "**missed**",
    }
    assert "299/s, 0 errors" in targets(results)
    one_error = targets([_result(human, p99=10.0, sse_p99=10.0, errors=1)])
    assert "10.0 ms, 1 errors | **missed**" in one_error  # an error misses the target however fast
    assert targets([_result("closed loop, 4 clients, random", sse_p99=None, rate=10.0)]) == ""  # no target
    assert targets([_result("sparc 5 × 4/s")]) == ""  # a quick run's loads have no targets
