"""schemathesis over the OpenAPI (``--checks all``): every answer is one the schema promises.

A real server in a thread, an admin's token (every route is reachable), a fixed seed, and a time
budget of about two minutes. The event stream is left out: it never ends, by design
(``tests/web/test_events.py`` covers it).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from app.config import Settings
from app.server import ServerThread
from tests.web.conftest import add_user

CONFIG = Path(__file__).with_name("schemathesis.toml")
BUDGET_S = 100


@pytest.mark.slow
def test_schemathesis_finds_no_failure_and_no_server_error(settings: Settings, tmp_path: Path) -> None:
    token = add_user(settings, "fuzz", "admin")
    exe = Path(sys.executable).with_name("schemathesis")
    with ServerThread(settings) as server:
        done = subprocess.run(
            [
                str(exe),
                "--config-file",
                str(CONFIG),
                "run",
                f"{server.url}/openapi.json",
                "--checks",
                "all",
                # A questionnaire belongs to a study's condition session only: for any other its 404
                # ("this session has no questionnaire") is the answer, not a created session gone
                # missing, but the check reads the inferred link POST /api/sessions → questionnaire
                # as one (its per-operation setting in the config does not reach the stateful phase).
                "--exclude-checks",
                "ensure_resource_availability",
                "--header",
                f"Authorization: Bearer {token}",
                "--exclude-path-regex",
                "events$",
                "--max-examples",
                "200",
                "--max-time",
                str(BUDGET_S),
                "--request-timeout",
                "10",
                "--seed",
                "1",
            ],
            capture_output=True,
            text=True,
            timeout=BUDGET_S + 120,
            cwd=tmp_path,
        )
    out = done.stdout + done.stderr
    assert done.returncode == 0, out[-6000:]
    generated = re.search(r"(\d+) generated, (\d+) passed", out)
    assert generated is not None and generated.group(1) == generated.group(2), out[-3000:]
    assert int(generated.group(1)) > 500
    print(out[out.find("SUMMARY") :])  # the figures, for the closing note (pytest -s)
