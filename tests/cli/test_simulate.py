"""``sparc simulate`` end to end on a few steps, figures included, and its bad input."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.experiment import TIDY_COLUMNS

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_simulate_writes_csv_figures_and_summary(tmp_path: Path, capsys):
    out = tmp_path / "out"
    rc = main(
        [
            "simulate",
            "--learner",
            "random",
            "--seeds",
            "2",
            "--steps",
            "40",
            "--out",
            str(out),
            "-q",
            "--jobs",
            "1",
        ]
    )
    assert rc == 0
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == TIDY_COLUMNS
    # 3 profiles + the random baseline, 2 seeds each, 40 steps each.
    assert len(rows) == 4 * 2 * 40
    assert {r["condition"] for r in rows} == {"supervised", "unsupervised"}
    assert {r["profile"] for r in rows} == {"high", "asymmetric", "low"}
    assert {r["proposed_action"] for r in rows} <= {"encouragement", "waving", "proposition"}
    for name in ("figure5.png", "figure4.png"):
        data = (out / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000
    printed = capsys.readouterr().out
    assert "| supervised | high | random | 2 |" in printed
    assert (out / "summary.md").read_text().strip() in printed


def test_simulate_in_worker_processes_matches_one_process(tmp_path: Path):
    args = [
        "simulate",
        "-p",
        "low",
        "-p",
        "0.7,0.5",
        "--learner",
        "paper",
        "--seeds",
        "2",
        "--steps",
        "30",
        "--no-baseline",
        "-q",
    ]
    assert main([*args, "--out", str(tmp_path / "a"), "--jobs", "1"]) == 0
    assert main([*args, "--out", str(tmp_path / "b"), "--jobs", "2"]) == 0
    a = (tmp_path / "a" / "results.csv").read_text()
    assert a == (tmp_path / "b" / "results.csv").read_text()
    assert "custom-0.7-0.5" in a


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--profile", "medium"], "unknown child profile 'medium'"),
        (["--profile", "1.2,0.5"], "motivation_threshold must be a number in [0, 1]"),
        (["--profile", "0.5,x"], "must be two numbers"),
        (["--learner", "deep"], "unknown learner 'deep'"),
        (["--steps", "0"], "steps must be positive"),
        (["--seeds", "-1"], "seeds must be positive"),
        (["--condition", "free"], "unknown condition 'free'"),
        (["--jobs", "0"], "jobs must be positive"),
        (["--seeds", "many"], "Invalid value for '--seeds'"),
        (["--supervisor", "robot"], "unknown supervisor 'robot': expected script or person"),
        (
            ["--supervisor", "person", "--countdown-s", "0.1"],
            "--countdown-s must be in [0.5, 60.0] s, got 0.1",
        ),
        (
            ["--supervisor", "person", "--error-p", "1.5"],
            "--error-p must be a probability in [0, 1], got 1.5",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, message, tmp_path: Path, capsys):
    rc = main(["simulate", *args, "--out", str(tmp_path / "o"), "-q"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("error: ") and message in err
    assert err.count("\n") == 1
    assert not (tmp_path / "o" / "results.csv").exists()


def test_unwritable_output_folder(tmp_path: Path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    rc = main(["simulate", "--out", str(blocker / "sub"), "-q", "--steps", "5", "--seeds", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot write to output folder" in err and err.count("\n") == 1


def test_console_script_prints_no_traceback(tmp_path: Path):
    proc = subprocess.run(
        [sys.executable, "-m", "app", "simulate", "--learner", "nope", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    expected = "error: unknown learner 'nope': expected one of sparc, paper, random, knn, logreg, gp"
    assert proc.stderr.strip() == expected


def test_simulate_stores_each_run_as_a_session_that_replays(tmp_path: Path):
    from app.sessions.build import resume_interaction
    from app.sessions.coaching import expert_action
    from app.store import Store, open_database

    url = f"sqlite:///{tmp_path / 'runs.db'}"
    args = [
        "simulate",
        "-p",
        "asymmetric",
        "-p",
        "0.7,0.5",
        "--learner",
        "paper",
        "--seeds",
        "2",
        "--steps",
        "25",
    ]
    assert main([*args, "--out", str(tmp_path / "o"), "-q", "--jobs", "1", "--db", url]) == 0
    db = open_database(url)
    try:
        store = Store(db)
        sessions = store.list_sessions()
        assert len(sessions) == 2 * 2 + 2  # two profiles and the baseline, two seeds each
        assert {s.status for s in sessions} == {"ended"}
        assert {s.step_count for s in sessions} == {25}
        custom = [s for s in sessions if s.spec.profile == "custom"]
        assert {(s.spec.motivation_threshold, s.spec.engagement_threshold) for s in custom} == {(0.7, 0.5)}
        # The stored settings and seed rebuild each run exactly: replaying its log never diverges.
        for s in sessions:
            assert resume_interaction(store, s.id).step_index == 25
            # Each step is stored with the expert's choice (the store is handed it, as data).
            expected = [expert_action(r.state, s.spec) for r in store.steps(s.id)]
            assert store.expert_actions(s.id) == expected
    finally:
        db.dispose()


def test_simulate_starts_from_a_pretrained_model(tmp_path: Path, capsys):
    from app.learner import make_learner
    from app.sessions.model_files import save_model
    from app.supervisor import ScriptedSupervisor

    learner = make_learner("paper", seed=0)
    rule = ScriptedSupervisor(0.9, 0.9)
    grid = np.random.default_rng(0).random((3000, 3)).astype(np.float32)
    for obs in grid:
        learner.learn(obs, rule.policy(obs))
    model = save_model(learner, tmp_path / "model.pt")

    def interventions(extra):
        out = tmp_path / ("p" if extra else "s")
        args = [
            "simulate",
            "-p",
            "low",
            "--learner",
            "paper",
            "--seeds",
            "3",
            "--steps",
            "60",
            "--no-baseline",
        ]
        assert main([*args, *extra, "--out", str(out), "-q", "--jobs", "1"]) == 0
        with (out / "results.csv").open() as f:
            return sum(r["intervened"] == "true" for r in csv.DictReader(f))

    assert interventions(["--pretrained", str(model)]) < interventions([])
    capsys.readouterr()
    assert main(["simulate", "--learner", "random", "--pretrained", str(model), "--out", str(tmp_path)]) == 2
    assert "is a 'paper' learner; pass --learner paper" in capsys.readouterr().err
    assert main(["simulate", "--pretrained", str(tmp_path / "missing.pt"), "--out", str(tmp_path)]) == 2
    assert "cannot read the model" in capsys.readouterr().err


def test_simulate_refuses_a_file_that_is_not_a_database(tmp_path: Path, capsys):
    bogus = tmp_path / "notes.db"
    bogus.write_text("these are my notes, not a database\n" * 100)
    rc = main(
        [
            "simulate",
            "--steps",
            "5",
            "--seeds",
            "1",
            "--db",
            f"sqlite:///{bogus}",
            "--out",
            str(tmp_path),
            "-q",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1
    assert bogus.read_text().startswith("these are my notes")


def test_simulate_with_a_person_like_supervisor(tmp_path: Path):
    args = ["simulate", "-p", "high", "--no-baseline", "--seeds", "2", "--steps", "60", "-q", "--jobs", "1"]
    assert main([*args, "--out", str(tmp_path / "script")]) == 0
    assert main([*args, "--supervisor", "person", "--countdown-s", "1.0", "--out", str(tmp_path / "p")]) == 0
    from app.experiment import build_specs, run_one
    from app.sim import get_profile

    (spec,) = build_specs([get_profile("high")], "random", 1, 300, baseline=False, person={"window_s": 1.0})
    records = run_one(spec).records
    kinds = {r.decision for r in records}
    assert "timed_out" in kinds and "accepted" in kinds  # a 1 s window: it misses some
    assert all(r.response_time_ms is None for r in records if r.decision == "timed_out")
    assert all(0 < r.response_time_ms <= 1000 for r in records if r.decision != "timed_out")
    with (tmp_path / "p" / "results.csv").open() as f:
        person_rows = list(csv.DictReader(f))
    with (tmp_path / "script" / "results.csv").open() as f:
        script_rows = list(csv.DictReader(f))
    assert len(person_rows) == len(script_rows) == 120
    assert person_rows != script_rows
