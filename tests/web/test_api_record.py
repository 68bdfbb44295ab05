"""Every step says how it was decided (``input``) and whether a page watched it (``watched``):
in the API's steps, the events, the export and its codebook; the page may say only key or pointer."""

from __future__ import annotations

import csv
import io
import json

from app.live.clock import FakeClock
from app.sessions.codebook import COLUMNS
from tests.web.conftest import TestClient, run_due_time_outs
from tests.web.test_api import create, decide, proposal
from tests.web.test_pages import HTMX


def test_steps_say_how_they_were_decided(client: TestClient, clock: FakeClock) -> None:
    sid = create(client, countdown_s=3.0)["id"]
    decide(client, sid, proposal(client, sid)["proposal_id"], None)
    pid = proposal(client, sid)["proposal_id"]
    r = client.post(f"/sessions/{sid}/decisions", data={"proposal_id": pid, "input": "key"}, headers=HTMX)
    assert r.status_code == 200, r.text
    pid = proposal(client, sid)["proposal_id"]
    client.post(f"/sessions/{sid}/decisions", data={"proposal_id": pid}, headers=HTMX)  # no input: a pointer
    proposal(client, sid)  # the script has the pending proposal: its countdown may run out
    clock.advance(3.0)
    run_due_time_outs(client)
    steps = client.get(f"/api/sessions/{sid}/steps").json()
    assert [(s["input"], s["watched"]) for s in steps] == [
        ("api", None),  # no page of the session has been open
        ("key", None),
        ("pointer", None),
        ("timer", None),
    ]


def test_a_page_may_say_only_key_or_pointer(client: TestClient) -> None:
    sid = create(client, countdown_s=None)["id"]
    pid = proposal(client, sid)["proposal_id"]
    for bad in ("timer", "api", "voice"):
        r = client.post(f"/sessions/{sid}/decisions", data={"proposal_id": pid, "input": bad}, headers=HTMX)
        assert r.status_code == 422 and "expected key or pointer" in r.text
    assert client.get(f"/api/sessions/{sid}/steps").json() == []  # nothing was decided


def test_a_visibility_report_must_be_understood(client: TestClient) -> None:
    sid = create(client)["id"]
    r = client.post(f"/sessions/{sid}/view", data={"view": "abc", "visible": "maybe"}, headers=HTMX)
    assert r.status_code == 422 and "visible must be true or false" in r.text
    r = client.post(f"/sessions/{sid}/view", data={"view": "abc", "visible": "false"}, headers=HTMX)
    assert r.status_code == 409 and "no page of this session" in r.text  # no such page is open


def test_a_drawn_report_restarts_the_countdown_once(client: TestClient, clock: FakeClock) -> None:
    sid = create(client, countdown_s=4.0)["id"]
    made = proposal(client, sid)
    clock.advance(1.0)
    r = client.post(f"/sessions/{sid}/shown", data={"proposal_id": made["proposal_id"]}, headers=HTMX)
    assert r.status_code == 200 and r.text == ""
    shown = proposal(client, sid)
    assert shown["shown_at"] is not None and shown["deadline"] > made["deadline"]
    clock.advance(1.0)
    client.post(f"/sessions/{sid}/shown", data={"proposal_id": made["proposal_id"]}, headers=HTMX)
    assert proposal(client, sid)["deadline"] == shown["deadline"]  # the first report only


def test_the_export_and_its_codebook_have_input_and_watched(client: TestClient) -> None:
    sid = create(client, countdown_s=None)["id"]
    decide(client, sid, proposal(client, sid)["proposal_id"], None)
    r = client.get(f"/sessions/{sid}/export?format=csv")
    assert r.status_code == 200, r.text
    (row,) = list(csv.DictReader(io.StringIO(r.text)))
    assert (row["input"], row["watched"]) == ("api", "")
    (line,) = client.get(f"/sessions/{sid}/export?format=jsonl").text.splitlines()
    assert (json.loads(line)["input"], json.loads(line)["watched"]) == ("api", None)
    described = {c.name: c for c in COLUMNS}
    assert described["input"].levels == ("key", "pointer", "api", "timer")
    assert described["watched"].type == "boolean"
