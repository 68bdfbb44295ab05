"""Each finding of the security test, as a test: the attack, and what the server does now.

``docs/security.md`` has the table (finding, test, before → after); ``bench/security_findings.py``
probes the same over HTTP against any tree.
"""

from __future__ import annotations

import csv
import io
import json
import os
import pickle
import re
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from app.config import Settings
from app.live.clock import FakeClock
from app.main import create_app
from app.sessions.export import neutralise_formula
from app.sessions.model_files import ModelShelf, read_model_file, save_model
from app.store import StoreError
from tests.web.conftest import TestClient, add_user, bearer

SESSION = {"learner": "random", "seed": 3, "countdown_s": None}


def new_session(client: TestClient, **body: Any) -> str:
    r = client.post("/api/sessions", json={**SESSION, **body})
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def a_model(folder: Path, name: str = "good.pt") -> Path:
    from app.learner import make_learner

    return save_model(make_learner("paper", seed=1), folder / name)


# -- any path as `pretrained` ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "path", ["/dev/zero", "/etc/passwd", "../web.db", "models/../../x", "/nonexistent/x.pt"]
)
def test_pretrained_is_a_name_never_a_path(client: TestClient, path: str) -> None:
    r = client.post("/api/sessions", json={"learner": "paper", "pretrained": path})
    assert r.status_code == 422 and "pattern" in r.text
    assert client.get("/api/sessions").json() == []


def test_odd_files_in_the_models_folder_get_the_same_answer_as_missing_ones(
    client: TestClient, settings: Settings
) -> None:
    folder = Path(settings.models_dir)
    folder.mkdir()
    a_model(folder)
    os.mkfifo(folder / "pipe.pt")  # a FIFO blocked the server's threads
    (folder / "zero.pt").symlink_to("/dev/zero")  # /dev/zero took it to 4 GB
    with (folder / "huge.pt").open("wb") as f:
        f.truncate(settings.max_model_bytes + 1)  # sparse: no disk used
    answers = {}
    for name in ("pipe.pt", "zero.pt", "huge.pt", "missing.pt"):
        r = client.post("/api/sessions", json={"learner": "paper", "pretrained": name})
        assert r.status_code == 422
        answers[name] = r.json()["detail"].replace(name, "NAME")
    assert len(set(answers.values())) == 1  # no oracle: the same sentence for each
    assert "the models are: good.pt)" in answers["missing.pt"]  # links, FIFOs and big files are not listed
    assert client.get("/api/sessions").json() == []
    assert client.get("/api/models").json() == {"models": ["good.pt"]}
    s = client.post("/api/sessions", json={"learner": "paper", "pretrained": "good.pt"})
    assert s.status_code == 201 and s.json()["pretrained"] == "good.pt"


def test_reading_a_model_refuses_devices_fifos_and_big_files(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    big = tmp_path / "big"
    with big.open("wb") as f:
        f.truncate(2048)
    for path, message in (("/dev/zero", "not a regular file"), (fifo, "not a regular file"), (big, "larger")):
        with pytest.raises(StoreError, match=message):
            read_model_file(path, max_bytes=1024)
    assert read_model_file(big, max_bytes=4096) == b"\0" * 2048


class _Boom:
    def __reduce__(self) -> tuple[Any, ...]:
        return (os.system, ("touch /tmp/sparc-pwned-by-a-model",))


def test_uploads_researchers_only_checked_and_never_run(
    settings: Settings, clock: FakeClock, token: str, tmp_path: Path
) -> None:
    researcher = bearer(add_user(settings, "rita", "researcher"))
    good = a_model(tmp_path).read_bytes()
    evil = pickle.dumps({"format": "sparc-model/1", "name": "paper", "state_dict": _Boom()})
    with TestClient(create_app(settings, clock=clock)) as client:
        url = "/api/models?name=shared.pt"
        assert client.post(url, content=good, headers=bearer(token)).status_code == 403  # a trainee
        for body, name in ((evil, "evil.pt"), (b"junk", "junk.pt")):
            r = client.post(f"/api/models?name={name}", content=body, headers=researcher)
            assert r.status_code == 422, r.text
        assert not Path("/tmp/sparc-pwned-by-a-model").exists()  # weights_only: the pickle never ran
        assert client.post("/api/models?name=../x.pt", content=good, headers=researcher).status_code == 422
        big = b"x" * (settings.max_model_bytes + 1)
        assert client.post("/api/models?name=big.pt", content=big, headers=researcher).status_code == 413
        r = client.post(url, content=good, headers=researcher)
        assert r.status_code == 201 and r.json() == {"models": ["shared.pt"]}
        again = client.post(url, content=good, headers=researcher)
        assert again.status_code == 422 and "exists already" in again.json()["detail"]
        assert ModelShelf(settings.models_dir).names() == ["shared.pt"]
        body = {"learner": "paper", "pretrained": "shared.pt"}
        assert client.post("/api/sessions", json=body, headers=bearer(token)).status_code == 201


# -- bodies: non-finite numbers, loose types, proposal ids --------------------------------------------


@pytest.mark.parametrize("raw", ["NaN", "Infinity", "-Infinity", "1e400"])
@pytest.mark.parametrize("field", ["seed", "countdown_s", "name"])
def test_non_finite_numbers_are_422_not_500(client: TestClient, raw: str, field: str) -> None:
    body = f'{{"{field}": {raw}}}'
    r = client.post("/api/sessions", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["detail"]
    sid = new_session(client)
    raw_decision = f'{{"proposal_id": "{sid}:0", "response_time_ms": {raw}}}'
    r = client.post(
        f"/api/sessions/{sid}/decisions", content=raw_decision, headers={"content-type": "application/json"}
    )
    assert r.status_code == 422
    assert client.get(f"/api/sessions/{sid}").json()["step"] == 0


#: A lone UTF-16 surrogate as JSON writes it: valid JSON, but no UTF-8 text (hardening finding 11:
#: the 422 that echoed it could not be encoded, a 500 on eight routes).
LONE = "\\ud800"


@pytest.mark.parametrize(
    ("path", "raw"),
    [
        ("/api/sessions", f'{{"name": "{LONE}"}}'),
        ("/api/sessions", f'{{"name": "a", "seed": "{LONE}"}}'),
        ("/api/sessions", f'{{"name": "a", "{LONE}": 1}}'),
        ("/api/sessions/{sid}/decisions", f'{{"proposal_id": "{LONE}"}}'),
        ("/api/sessions/{sid}/decisions", f'{{"proposal_id": "{{sid}}:0", "action": "{LONE}"}}'),
        ("/api/sessions/{sid}/steps/0/exclude", f'{{"reason": "{LONE}"}}'),
        ("/api/studies", f'{{"name": "{LONE}"}}'),
        ("/api/studies/x/participants", f'{{"username": "{LONE}"}}'),
        ("/api/sessions/{sid}/questionnaire", f'{{"mental": "{LONE}"}}'),
    ],
)
def test_a_lone_surrogate_in_any_text_is_a_4xx_that_names_it_not_a_500(
    client: TestClient, path: str, raw: str
) -> None:
    sid = new_session(client)
    r = client.post(
        path.format(sid=sid), content=raw.replace("{sid}", sid), headers={"content-type": "application/json"}
    )
    assert 400 <= r.status_code < 500, r.text
    assert r.json()["detail"]  # a JSON answer that says what is wrong
    assert client.get(f"/api/sessions/{sid}").json()["step"] == 0  # and nothing changed


@pytest.mark.parametrize(
    "body",
    [{"seed": "7"}, {"seed": True}, {"seed": 7.0}, {"countdown_s": True}, {"countdown_s": "3"}],
)
def test_numbers_must_be_numbers(client: TestClient, body: dict[str, Any]) -> None:
    r = client.post("/api/sessions", json={"learner": "random", **body})
    assert r.status_code == 422, r.text
    child = {"motivation_threshold": "0.5", "engagement_threshold": 0.5}
    assert client.post("/api/sessions", json={"child": child}).status_code == 422
    assert client.get("/api/sessions").json() == []


def test_decisions_have_strict_types_and_canonical_proposal_ids(client: TestClient) -> None:
    sid = new_session(client)
    for bad in ({"response_time_ms": "5"}, {"response_time_ms": True}):
        r = client.post(f"/api/sessions/{sid}/decisions", json={"proposal_id": f"{sid}:0", **bad})
        assert r.status_code == 422
    for pid in (f"{sid}:00", f"{sid}:+0", f"{sid}:٠", f"{sid}: 0", f"{sid}:0 "):
        r = client.post(f"/api/sessions/{sid}/decisions", json={"proposal_id": pid})
        assert r.status_code == 409 and "not pending" in r.json()["detail"], pid
    assert client.get(f"/api/sessions/{sid}").json()["step"] == 0
    r = client.post(f"/api/sessions/{sid}/decisions", json={"proposal_id": f"{sid}:0", "response_time_ms": 5})
    assert r.status_code == 200


# -- what comes back out: CSV, pages ----------------------------------------------------------------

FORMULAS = ["=1+1", '=HYPERLINK("http://x.example","click")', "@SUM(A1:A2)", "+1", "-1", "\tx", "\r=1"]


def test_neutralise_formula() -> None:
    for text in FORMULAS:
        assert neutralise_formula(text) == "'" + text
    for text in ("plain", "1+1", "a=b", "", None, "'=already"):
        assert neutralise_formula(text) == text


@pytest.mark.parametrize("name", FORMULAS)
def test_csv_neutralises_formulas_and_the_other_formats_keep_the_text(client: TestClient, name: str) -> None:
    sid = new_session(client, name=name)
    client.post(f"/api/sessions/{sid}/decisions", json={"proposal_id": f"{sid}:0"})
    text = client.get(f"/api/sessions/{sid}/steps?format=csv").text
    stored = client.get(f"/api/sessions/{sid}").json()["name"]  # as given, less surrounding spaces
    (row,) = csv.DictReader(io.StringIO(text))
    assert row["session_name"] == neutralise_formula(stored)
    assert row["session_name"].startswith("'") or not stored.startswith(("=", "+", "-", "@"))
    assert isinstance(float(row["reward"]), float)  # numbers are never touched (a negative neither)
    (line,) = client.get(f"/api/sessions/{sid}/steps?format=jsonl").text.splitlines()
    assert json.loads(line)["session_name"] == stored
    table = pq.read_table(io.BytesIO(client.get(f"/api/sessions/{sid}/steps?format=parquet").content))
    assert table.column("session_name").to_pylist() == [stored]


XSS = ["<script>alert(1)</script>", '"><img src=x onerror=alert(1)>', "</title><svg onload=alert(1)>"]


def test_free_text_is_escaped_on_every_page(client: TestClient) -> None:
    for payload in XSS:
        sid = new_session(client, name=payload)
        client.post(f"/api/sessions/{sid}/decisions", json={"proposal_id": f"{sid}:0"})
        for path in ("/", "/partials/sessions", f"/sessions/{sid}", f"/sessions/{sid}/review"):
            page = client.get(path).text
            assert payload not in page, (path, payload)
        client.post(f"/api/sessions/{sid}/end")
        assert payload not in client.get(f"/sessions/{sid}").text  # the ended session's review


def test_no_page_has_an_inline_script_and_every_answer_the_headers(client: TestClient) -> None:
    sid = new_session(client)
    for path in ("/", f"/sessions/{sid}", f"/sessions/{sid}/review", "/login", "/docs", "/api/sessions"):
        r = client.get(path)
        assert r.status_code == 200, path
        csp = r.headers["content-security-policy"]
        assert "default-src 'self'" in csp and "frame-ancestors 'none'" in csp and "script-src 'self'" in csp
        assert "unsafe-inline" not in csp.split("script-src")[1].split(";")[0]
        assert r.headers["x-content-type-options"] == "nosniff"
        assert r.headers["referrer-policy"] == "same-origin" and r.headers["x-frame-options"] == "DENY"
        if "html" in r.headers["content-type"]:
            # Every script has a src; a JSON data block (type="application/json") runs nothing.
            assert not re.search(r"<script(?![^>]*\b(?:src=|type=\"application/json\"))[^>]*>", r.text), path
            assert not re.search(r"\son[a-z]+\s*=", r.text), path  # no onclick= and the like
    assert client.get("/static/app.css").headers["x-content-type-options"] == "nosniff"


# -- host names ----------------------------------------------------------------------------------


def test_only_our_host_names_are_answered(settings: Settings, clock: FakeClock, token: str) -> None:
    mine = settings.model_copy(update={"allowed_hosts": ("127.0.0.1", "localhost", "::1", "sparc.lan")})
    with TestClient(
        create_app(mine, clock=clock), base_url="http://127.0.0.1:8000", headers=bearer(token)
    ) as c:
        for host in ("attacker.example", "127.0.0.1.attacker.example", "sparc.lan.evil", ""):
            r = c.get("/api/sessions", headers={"Host": host})
            assert r.status_code == 400 and "SPARC_ALLOWED_HOSTS" in r.json()["detail"], host
        for host in ("127.0.0.1:8000", "localhost", "[::1]:8000", "SPARC.lan:8443"):
            assert c.get("/api/sessions", headers={"Host": host}).status_code == 200, host


def test_the_default_hosts_are_the_loopback_names() -> None:
    assert Settings().allowed_hosts == ("127.0.0.1", "localhost", "::1")
    with pytest.raises(ValueError, match="allowed_hosts"):
        Settings(allowed_hosts=("http://x.example",))


# -- pagination, the OpenAPI's promises --------------------------------------------------------------


def test_lists_come_a_page_at_a_time(client: TestClient) -> None:
    ids = [new_session(client, name=f"s{i}") for i in range(5)]
    first = client.get("/api/sessions?limit=2")
    assert [s["id"] for s in first.json()] == ids[:2]
    assert 'rel="next"' in first.headers["link"] and "offset=2" in first.headers["link"]
    assert [s["id"] for s in client.get("/api/sessions?limit=2&offset=4").json()] == ids[4:]
    assert "link" not in client.get("/api/sessions?limit=2&offset=4").headers
    for bad in ("limit=0", "limit=501", "offset=-1", "limit=x"):
        assert client.get(f"/api/sessions?{bad}").status_code == 422


def test_options_names_every_method_of_a_path(client: TestClient) -> None:
    r = client.options("/api/sessions")
    assert r.status_code == 405 and set(r.headers["allow"].split(", ")) == {"GET", "POST"}


def test_limits_on_running_sessions_are_429(settings: Settings, clock: FakeClock, token: str) -> None:
    few = settings.model_copy(update={"max_running_per_user": 1})
    with TestClient(create_app(few, clock=clock), headers=bearer(token)) as c:
        sid = new_session(c)
        r = c.post("/api/sessions", json=SESSION)
        assert r.status_code == 429 and "limit" in r.json()["detail"] and r.headers["retry-after"]
        c.post(f"/api/sessions/{sid}/pause")
        new_session(c)
        assert c.post(f"/api/sessions/{sid}/resume").status_code == 429
