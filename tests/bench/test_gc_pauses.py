"""bench.gc_pauses: the probed server logs its collections, and the heap is frozen only when asked."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.gc_pauses import main, run_once
from bench.live_load import Scenario


@pytest.mark.slow
def test_a_tiny_load_counts_its_full_collections_and_its_decisions(tmp_path: Path) -> None:
    sc = Scenario("gc", "sparc", 2, 4.0, 1.0, 2)
    for freeze in (False, True):
        folder = tmp_path / str(freeze)
        folder.mkdir()
        f = run_once(folder, freeze=freeze, sc=sc)
        assert f["decisions"] >= 4  # 2 sessions, 4/s, 1 s: every decision answered
        assert f["p99"] > 0
        lines = (folder / "gc.log").read_text().splitlines()
        assert lines and all(line.split()[1] in ("0", "1", "2") for line in lines)


def test_bad_arguments_are_one_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--rounds", "0"])
    assert exc.value.code == 2
    assert "--rounds and --sessions must be positive" in capsys.readouterr().err
