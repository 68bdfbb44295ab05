"""``sparc simulate`` end to end on a few steps, figures included, and its bad input."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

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
    assert proc.stderr.strip() == "error: unknown learner 'nope': expected one of sparc, paper, random"
