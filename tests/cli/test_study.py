"""``sparc study simulate | create``: a study file run with virtual participants, or stored."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from app.cli import main
from app.store import Store, open_database

SMALL = """
name = "small"
participants = 4
[[conditions]]
name = "sparc"
learner = "sparc"
steps = 25
countdown_s = 3.0
[[conditions]]
name = "wizard"
learner = "wizard"
steps = 25
"""


@pytest.fixture
def study_file(tmp_path: Path) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(SMALL)
    return path


def test_simulate_prints_the_results_and_the_participants_needed(
    study_file: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    assert main(["study", "simulate", str(study_file), "--participants", "4", "--out", str(out), "-q"]) == 0
    text = capsys.readouterr().out
    assert "small: 4 virtual participants" in text
    assert "| intervention_ratio | sparc − wizard | 4 |" in text
    assert "80 % power on the intervention ratio, sparc vs wizard:" in text
    frame = pd.read_csv(out / "results.csv")
    assert len(frame) == 8 and set(frame["condition"]) == {"sparc", "wizard"}
    assert (frame.loc[frame["condition"] == "wizard", "intervention_ratio"] == 1.0).all()
    assert frame.loc[frame["condition"] == "sparc", "intervention_ratio"].between(0, 1).all()
    # Each participant's order is the Latin square's row: P01 sparc first, P02 wizard first.
    first = frame[frame["position"] == 1].set_index("participant")["condition"].to_dict()
    assert first == {"P01": "sparc", "P02": "wizard", "P03": "sparc", "P04": "wizard"}
    assert (out / "figure.png").read_bytes().startswith(b"\x89PNG")
    assert (out / "datapackage.json").exists() and (out / "results.parquet").exists()


def test_the_same_seed_gives_the_same_study(study_file: Path, tmp_path: Path, capsys) -> None:
    for name in ("a", "b"):
        args = [
            "study",
            "simulate",
            str(study_file),
            "--participants",
            "2",
            "--out",
            str(tmp_path / name),
            "-q",
        ]
        assert main(args) == 0
    a, b = (pd.read_csv(tmp_path / n / "results.csv") for n in ("a", "b"))
    assert a["interventions"].tolist() == b["interventions"].tolist()


def test_create_stores_the_study(study_file: Path, tmp_path: Path, capsys) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    assert main(["users", "add", "boss", "--role", "admin", "--db", url]) == 0
    assert main(["study", "create", str(study_file), "--db", url]) == 0
    assert "created study" in capsys.readouterr().out
    assert main(["users", "add", "rita", "--role", "researcher", "--db", url]) == 0
    assert main(["study", "create", str(study_file), "--as", "rita", "--db", url]) == 0
    store = Store(open_database(url))
    try:
        first, second = store.studies.studies()
        assert first.name == "small" and [c["name"] for c in first.design["conditions"]] == [
            "sparc",
            "wizard",
        ]
        assert (first.created_by, second.created_by) == ("boss", "rita")  # the only admin, then --as
    finally:
        store.close()


@pytest.mark.parametrize(
    ("users", "args", "message"),
    [
        ([], [], "no admin yet to create the study: say who does with --as USER"),
        ([("a1", "admin"), ("a2", "admin")], [], "2 admins (a1, a2): say which one"),
        ([("tom", "trainee")], ["--as", "tom"], "'tom' is a trainee; a study is created by a researcher"),
        ([], ["--as", "ghost"], "--as: no user named 'ghost'"),
    ],
)
def test_create_says_who_must_create_the_study(
    study_file: Path, tmp_path: Path, capsys, users: list[tuple[str, str]], args: list[str], message: str
) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    for name, role in users:
        assert main(["users", "add", name, "--role", role, "--db", url]) == 0
    capsys.readouterr()
    assert main(["study", "create", str(study_file), *args, "--db", url]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("error: ") and message in line
    store = Store(open_database(url))
    try:
        assert store.studies.studies() == []  # nothing created
    finally:
        store.close()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (SMALL.replace('learner = "wizard"', 'learner = "oracle"'), "unknown learner 'oracle'"),
        (SMALL.replace("steps = 25\ncountdown_s = 3.0", "steps = 0"), "steps must be a whole number"),
        ("name = ", "is not a valid TOML file"),
    ],
)
def test_a_bad_study_file_is_one_line_and_exit_2(tmp_path: Path, capsys, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    url = f"sqlite:///{tmp_path / 's.db'}"
    assert main(["study", "simulate", str(path), "-q"]) == 2
    assert main(["study", "create", str(path), "--db", url]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("error: ") and message in line for line in err)
    assert not (tmp_path / "s.db").exists()
