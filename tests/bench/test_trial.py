"""The trial's command line refuses what it cannot run, with a message, before starting anything."""

from __future__ import annotations

import subprocess
import sys


def test_a_bad_argument_is_refused_with_a_message() -> None:
    for args in (["--countdown", "0"], ["--gaps", "17", "-1"], ["--block", "0"]):
        done = subprocess.run(
            [sys.executable, "-m", "bench.trial", *args], capture_output=True, text=True, check=False
        )
        assert done.returncode == 2 and "must be positive" in done.stderr, (args, done.stderr)
