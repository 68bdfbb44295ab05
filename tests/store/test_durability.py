"""Durability: a writer killed with SIGKILL mid-run loses none of the steps it reported committed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from app.sessions.build import resume_interaction
from app.store import Store, open_database

WRITER = textwrap.dedent(
    """
    import sys
    from app.domain import SessionSpec
    from app.sessions.build import build_interaction
    from app.store import Store, open_database
    from app.supervisor import ScriptedSupervisor

    db = open_database(sys.argv[1])
    db.upgrade()
    store = Store(db)
    spec = SessionSpec(name="crash", learner="paper", seed=7, supervisor_kind="script")
    info = store.create_session(spec)
    print("session", info.id, flush=True)
    interaction = build_interaction(spec)
    supervisor = ScriptedSupervisor(0.6, 0.6)
    for _ in range(1_000_000):
        record = interaction.step(supervisor)
        store.append_step(info.id, record)
        # Reported only after the commit returned: this step must survive anything now.
        print("committed", record.step, flush=True)
    """
)


@pytest.mark.slow
def test_sigkill_mid_run_keeps_every_committed_step(database_url: str) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, database_url],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    lines: list[str] = []
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if line.startswith("committed") and int(line.split()[1]) >= 300:
                break
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        # The writer runs ahead of what was read so far: what it printed before it died is in the pipe.
        lines += proc.stdout.read().splitlines()
        stderr = proc.stderr.read() if proc.stderr else ""
        proc.stdout.close()
        if proc.stderr:
            proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL, stderr
    session_id = next(line.split()[1] for line in lines if line.startswith("session"))
    reported = [int(line.split()[1]) for line in lines if line.startswith("committed")]
    assert reported == list(range(len(reported))) and len(reported) > 300
    committed = reported[-1]

    db = open_database(database_url)
    try:
        assert db.integrity_check() == "ok"
        store = Store(db)
        rows = store.steps(session_id)
        info = store.get_session(session_id)
        # Every step reported committed is there, and nothing beyond what was attempted: the writer
        # reports each step after its commit, so at most one (committed, not yet reported) follows.
        assert [r.step for r in rows] == list(range(len(rows)))
        assert committed + 1 <= len(rows) <= committed + 2
        assert info.step_count == len(rows)
        assert info.interventions == sum(r.intervened for r in rows)
        # And the session carries on from its log.
        interaction = resume_interaction(store, session_id)
        assert interaction.step_index == len(rows)
    finally:
        db.dispose()
