"""bench.common and the report writer of ``python -m bench``."""

from __future__ import annotations

import math

from bench.__main__ import marker, render
from bench.common import Summary, fmt, machine_info, pct, table


def test_summary_percentiles() -> None:
    s = Summary.of(list(range(1, 101)))
    assert s.n == 100
    assert s.median == 50.5
    assert 99 <= s.p99 <= 100
    assert s.max == 100
    assert math.isnan(Summary.of([]).median)


def test_table_and_numbers() -> None:
    text = table(("a", "b"), [("x", 1)])
    assert text.splitlines() == ["| a | b |", "|---|---:|", "| x | 1 |"]
    assert fmt(1234.5, 0) == "1,234"
    assert fmt(float("nan")) == "n/a"
    assert pct(0.0123, 2) == "1.23%"


def test_machine_info_names_the_machine() -> None:
    info = machine_info()
    assert int(info["nproc"]) >= 1
    assert info["torch"].startswith("2.")


def test_render_replaces_only_its_sections_and_keeps_notes() -> None:
    first = render(None, {"workload": "W1", "headless": "H1"})
    start, end = marker("workload")
    assert f"{start}\nW1\n{end}" in first
    edited = first.replace(end, end + "\n\nA note written by hand.", 1)
    second = render(edited, {"workload": "W2"})
    assert "W2" in second and "W1" not in second
    assert "H1" in second
    assert "A note written by hand." in second


def test_the_runs_table_keeps_earlier_rows_with_and_without_a_host_probe() -> None:
    """Rows written before the probe or the stolen share existed read back without them; new rows
    carry theirs; all survive a rerun of another part unchanged."""
    from bench.__main__ import machine_section, previous_runs
    from bench.common import cpu_ticks, host_probe_ms, stolen_percent

    old = "| live | 2026-12-13 08:03 | `fee716c` | 0.32 → 1.35 |"
    probed = "| load | 2026-12-23 14:22 | `d9c5195` | 1.00 → 1.90 | 72 → 80 ms |"
    new = "| storage | 2026-12-23 19:12 | `6e6a440` | 1.42 → 1.59 | 21 → 36 ms | 12.8 % |"
    runs = previous_runs(f"text\n{old}\n{probed}\n{new}\nmore")
    assert runs == {
        "live": ("2026-12-13 08:03", "fee716c", 0.32, 1.35, None, None, None),
        "load": ("2026-12-23 14:22", "d9c5195", 1.0, 1.9, 72.0, 80.0, None),
        "storage": ("2026-12-23 19:12", "6e6a440", 1.42, 1.59, 21.0, 36.0, 12.8),
    }
    section = machine_section(runs)
    assert "`" not in section  # no commit hashes in the report
    assert "| live | 2026-12-13 08:03 | 0.32 → 1.35 | – | – |" in section
    assert "| load | 2026-12-23 14:22 | 1.00 → 1.90 | 72 → 80 ms | – |" in section
    assert "| storage | 2026-12-23 19:12 | 1.42 → 1.59 | 21 → 36 ms | 12.8 % |" in section
    without_commits = {name: (row[0], "", *row[2:]) for name, row in runs.items()}
    assert previous_runs(section) == without_commits
    probe = host_probe_ms()
    assert 0 < probe < 60_000
    before = cpu_ticks()
    host_probe_ms()
    stolen = stolen_percent(before, cpu_ticks())
    assert stolen is not None and 0 <= stolen <= 100  # on Linux; this suite runs there
    assert stolen_percent((5, 100), (15, 200)) == 10.0 and stolen_percent((0, 0), (0, 0)) is None
