"""A real session end to end, over a real server and a real MQTT broker (``docs/robots.md``).

A sensor codes the child (through the JSON API and on the MQTT topic), a supervisor decides (the
JSON API), the reference robot (``examples/robot.py``, a separate process) performs each action and
answers ``done``; the export is joined to the robot's own log on ``step``. The broker going away
mid-session (the test's own Mosquitto, frozen) pauses the session with the action undelivered,
and it resumes once the broker is back and the supervisor says so. The browser's side (the
observer page, the emergency stop) is ``tests/web/test_browser_world.py``.
"""

from __future__ import annotations

import csv
import io
import json
import queue
import re
import threading
import time
from collections.abc import Callable, Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import httpx
import pytest

from app.client import ApiError, SupervisorClient
from app.server import ServerThread
from tests.brokers import (
    MqttProbe,
    OwnBroker,
    RobotProcess,
    mqtt_probe,
    mqtt_url,
    own_broker,
    reference_robot,
    unique_prefix,
)

__all__ = ["mqtt_probe", "mqtt_url", "own_broker", "reference_robot"]

WAIT_S = 20.0
STEPS = 100


class Follower:
    """A session's JSON event stream, read on a thread of its own: wait for an event of a kind."""

    def __init__(self, client: SupervisorClient, session_id: str) -> None:
        self.events: queue.Queue[tuple[str, dict[str, Any], float]] = queue.Queue()
        self._thread = threading.Thread(target=self._read, args=(client, session_id), daemon=True)
        self._thread.start()

    def _read(self, client: SupervisorClient, session_id: str) -> None:
        try:
            for event, data in client.events(session_id):
                self.events.put((event, json.loads(data), time.time()))
        except (httpx.HTTPError, ApiError) as exc:  # the test ended and closed the client
            self.events.put(("closed", {"error": str(exc)}, time.time()))

    def wait(
        self, kind: str, test: Callable[[dict[str, Any]], bool] = lambda _d: True
    ) -> tuple[dict[str, Any], float]:
        """The next event of ``kind`` that passes ``test`` (the others are dropped), and when it came."""
        deadline = time.monotonic() + WAIT_S
        while (left := deadline - time.monotonic()) > 0:
            try:
                event, data, at = self.events.get(timeout=left)
            except queue.Empty:
                break
            if event == kind and test(data):
                return data, at
        pytest.fail(f"no {kind} event within {WAIT_S} s")


@pytest.fixture
def supervisor(live_server: ServerThread) -> Iterator[SupervisorClient]:
    with SupervisorClient(live_server.url, token=live_server.token) as client:  # type: ignore[attr-defined]
        yield client


def robot_session(client: SupervisorClient, broker: str, prefix: str, **settings: Any) -> dict[str, Any]:
    return client._call(
        "POST",
        "/api/sessions",
        json={
            "name": "a real session",
            "learner": "sparc",
            "seed": 3,
            "countdown_s": None,
            "robot": {"kind": "mqtt", "broker": broker, "prefix": prefix, "robot_timeout_s": 10.0},
            **settings,
        },
    )


def with_robot(
    client: SupervisorClient, broker: str, reference_robot: Callable[..., RobotProcess], folder: Path
) -> tuple[RobotProcess, str, Follower, Path]:
    """The reference robot on ``broker``, a session of a simulated child sent to it, its stream
    followed (the snapshot read); and the robot's log."""
    prefix, log = unique_prefix(), folder / "robot.jsonl"
    robot = reference_robot("--broker", broker, "--prefix", prefix, "--delay", "0.02", "--log", str(log))
    sid = robot_session(client, broker, prefix)["id"]
    follower = Follower(client, sid)
    follower.wait("snapshot")
    return robot, sid, follower, log


def broker_is_back(event: dict[str, Any]) -> bool:
    """The status event that says the broker is back (the notice that it went away says "until it
    is back", so the words alone are not enough)."""
    return bool(
        re.search(r"The MQTT broker at \S+ is back", event["session"]["attention"]["notices"][-1]["message"])
    )


def observe(client: SupervisorClient, session_id: str, state: tuple[float, float, float]) -> None:
    values = dict(zip(("performance", "engagement", "motivation"), state, strict=True))
    client._call("POST", f"/api/sessions/{session_id}/observations", json={**values, "coder": "sensor-api"})


def child(step: int) -> tuple[float, float, float]:
    """What the sensor sees after ``step``: a child who warms up, then tires, then warms up."""
    phase = (step % 30) / 30
    return (round(0.2 + 0.6 * phase, 3), round(0.9 - 0.5 * phase, 3), round(0.3 + 0.6 * phase, 3))


def test_a_hundred_steps_with_a_sensor_a_supervisor_and_the_reference_robot(
    supervisor: SupervisorClient,
    mqtt_url: str,
    reference_robot: Callable[..., RobotProcess],
    mqtt_probe: Callable[[str], MqttProbe],
    tmp_path: Path,
) -> None:
    prefix = unique_prefix()
    log = tmp_path / "robot.jsonl"
    reference_robot("--broker", mqtt_url, "--prefix", prefix, "--delay", "0.02", "--log", str(log))
    probe = mqtt_probe(mqtt_url)
    probe.subscribe(f"{prefix}/+/action")
    session = robot_session(supervisor, mqtt_url, prefix, source="observed", settle_s=5.0)
    sid = session["id"]
    follower = Follower(supervisor, sid)
    follower.wait("snapshot")
    observe(supervisor, sid, child(-1))  # the first observation: the first proposal
    sources = []
    for step in range(STEPS):
        proposal, _at = follower.wait("proposal", lambda d, s=step: d["proposal"]["step"] == s)
        pid = proposal["proposal"]["proposal_id"]
        action = (
            None
            if step % 3
            else ("waving" if proposal["proposal"]["action"] != "waving" else "encouragement")
        )
        supervisor.decide(sid, pid, action)
        follower.wait(
            "performing", lambda d, s=step: d["performing"]["step"] == s and d["performing"]["done_at"]
        )
        # The robot is done: the sensor codes the child, on the API and on MQTT in turn.
        if step % 2:
            observe(supervisor, sid, child(step))
            sources.append("api")
        else:
            values = dict(zip(("performance", "engagement", "motivation"), child(step), strict=True))
            probe.publish(f"{prefix}/{sid}/observation", {**values, "coder": "sensor-mqtt"})
            sources.append("mqtt")
        follower.wait("performed", lambda d, s=step: d["step"]["step"] == s)

    # Every action published once and in order.
    actions = probe.wait_for(STEPS, f"{prefix}/{sid}/action")
    assert [a["step"] for a in actions] == list(range(STEPS))
    assert len(probe.payloads(f"{prefix}/{sid}/action")) == STEPS

    steps = supervisor.steps(sid)
    assert [s["robot_status"] for s in steps] == ["done"] * STEPS
    assert [s["state_source"] for s in steps] == ["api", *sources[:-1]]  # each made on the one before
    assert [a["action"] for a in actions] == [s["executed_action"] for s in steps]
    for s, source in zip(steps, sources, strict=True):  # the state after is what the sensor saw then
        assert s["state_after"] == pytest.approx(
            dict(zip(("performance", "engagement", "motivation"), child(s["step"]), strict=True))
        ), source

    # The export joined to the robot's own log on step.
    robot = [json.loads(line) for line in log.read_text().splitlines()]
    by_step = {r["step"]: r for r in robot if r["session_id"] == sid}
    rows = list(csv.DictReader(io.StringIO(supervisor.export(sid, "csv").decode())))
    assert len(rows) == STEPS == len(by_step)
    for row in rows:
        logged = by_step[int(row["step"])]
        assert (logged["action"], logged["status"]) == (row["executed_action"], row["robot_status"])
        assert logged["proposal_id"] == row["proposal_id"]
        assert row["state_source"] in ("api", "mqtt") and row["expert_action"] == ""  # no expert
    assert supervisor.session(sid)["step"] == STEPS


def test_from_the_robots_done_to_the_next_proposal(
    supervisor: SupervisorClient,
    mqtt_url: str,
    reference_robot: Callable[..., RobotProcess],
    tmp_path: Path,
) -> None:
    """Latency from the robot's ``done`` (its own clock, the same machine's) to the next proposal
    reaching the supervisor's event stream; printed, never asserted (``docs/robots.md``)."""
    _robot, sid, follower, log = with_robot(supervisor, mqtt_url, reference_robot, tmp_path)  # no sensor
    arrived: dict[int, float] = {}
    proposal = {"proposal": supervisor.proposal(sid)}  # made with the session, before the stream
    for step in range(1, 41):
        supervisor.decide(sid, proposal["proposal"]["proposal_id"], None)
        proposal, at = follower.wait("proposal", lambda d, s=step: d["proposal"]["step"] == s)
        arrived[step] = at
    robot = [json.loads(line) for line in log.read_text().splitlines()]
    answered = {r["step"]: r["answered_at"] for r in robot if r["session_id"] == sid}
    gaps = sorted(
        (arrived[step] - datetime.fromisoformat(answered[step - 1]).timestamp()) * 1000 for step in arrived
    )
    assert len(gaps) == 40 and all(g > 0 for g in gaps)  # the proposal comes after the done, each time
    print(f"done -> next proposal: p50 {gaps[len(gaps) // 2]:.1f} ms, p99 {gaps[-1]:.1f} ms over {len(gaps)}")


def test_the_broker_going_away_pauses_with_the_action_undelivered_and_resumes_when_it_is_back(
    supervisor: SupervisorClient,
    own_broker: OwnBroker,
    reference_robot: Callable[..., RobotProcess],
    tmp_path: Path,
) -> None:
    robot, sid, follower, log = with_robot(supervisor, own_broker.url, reference_robot, tmp_path)
    supervisor.decide(sid, supervisor.proposal(sid)["proposal_id"], None)
    for step in range(1, 3):
        proposal, _at = follower.wait("proposal", lambda d, s=step: d["proposal"]["step"] == s)
        supervisor.decide(sid, proposal["proposal"]["proposal_id"], None)
    proposal, _at = follower.wait("proposal", lambda d: d["proposal"]["step"] == 3)

    own_broker.pause()  # the broker stops answering: the next action cannot be delivered
    supervisor.decide(sid, proposal["proposal"]["proposal_id"], None)
    paused, _at = follower.wait("status", lambda d: d["session"]["status"] == "paused")
    notice = paused["session"]["attention"]["notices"][-1]
    assert notice["kind"] == "robot"
    steps = supervisor.steps(sid)
    assert len(steps) == 4 and steps[3]["robot_status"] is None  # decided, not performed
    assert supervisor.session(sid)["pending_proposal_id"] is None  # no next step runs

    own_broker.resume()
    follower.wait("status", broker_is_back)
    supervisor.resume(sid)
    follower.wait("proposal", lambda d: d["proposal"]["step"] == 4)
    steps = supervisor.steps(sid)
    assert [s["robot_status"] for s in steps] == ["done"] * 4
    performed = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["step"] for r in performed if r["session_id"] == sid] == [0, 1, 2, 3]  # step 3 once
    assert robot.process.poll() is None


def test_a_broker_that_stops_pauses_the_session_and_it_goes_on_after_it_is_back(
    supervisor: SupervisorClient,
    own_broker: OwnBroker,
    reference_robot: Callable[..., RobotProcess],
    tmp_path: Path,
) -> None:
    robot, sid, follower, _log = with_robot(supervisor, own_broker.url, reference_robot, tmp_path)
    supervisor.decide(sid, supervisor.proposal(sid)["proposal_id"], None)
    proposal, _at = follower.wait("proposal", lambda d: d["proposal"]["step"] == 1)

    own_broker.stop()  # the connection drops: the session pauses before anything else can run
    paused, _at = follower.wait("status", lambda d: d["session"]["status"] == "paused")
    assert "went away" in paused["session"]["attention"]["notices"][-1]["message"]
    with pytest.raises(ApiError) as refused:
        supervisor.decide(sid, proposal["proposal"]["proposal_id"], None)
    assert refused.value.status == 409  # paused: no decision, no step
    own_broker.start()
    follower.wait("status", broker_is_back)
    # A restarted broker forgot every subscription: resume once the robot listens again (a person
    # at the robot sees it; otherwise its silence pauses the session again, as the notice says).
    assert robot.out.wait_for(lambda line: line == "subscribed again") is not None
    supervisor.resume(sid)
    restarted, _at = follower.wait("proposal", lambda d: d["proposal"]["step"] == 1)
    supervisor.decide(sid, restarted["proposal"]["proposal_id"], None)
    follower.wait("proposal", lambda d: d["proposal"]["step"] == 2)
    assert [s["robot_status"] for s in supervisor.steps(sid)] == ["done", "done"]


def test_the_emergency_stop_reaches_the_robot_and_every_stream(
    supervisor: SupervisorClient,
    mqtt_url: str,
    reference_robot: Callable[..., RobotProcess],
    mqtt_probe: Callable[[str], MqttProbe],
    tmp_path: Path,
) -> None:
    """From the stop request to the robot's ``stop`` message and to the paused state on another
    stream of the session, 20 times; printed, never asserted (``docs/robots.md``)."""
    robot, sid, follower, _log = with_robot(supervisor, mqtt_url, reference_robot, tmp_path)
    prefix = supervisor.session(sid)["robot"]["prefix"]
    probe = mqtt_probe(mqtt_url)
    probe.subscribe(f"{prefix}/{sid}/stop")
    to_robot, to_stream = [], []
    for n in range(1, 21):
        pressed = time.time()
        stopped = supervisor._call("POST", f"/api/sessions/{sid}/stop")
        assert stopped["status"] == "paused"
        message = probe.wait_for(n, f"{prefix}/{sid}/stop")[-1]
        to_robot.append((probe.arrivals(f"{prefix}/{sid}/stop")[-1] - pressed) * 1000)
        _data, at = follower.wait(
            "status", lambda d: [n["kind"] for n in d["session"]["attention"]["notices"]][-1:] == ["stopped"]
        )
        to_stream.append((at - pressed) * 1000)
        assert message["by"] == "tester" and message["reason"] == "emergency stop"
        supervisor.resume(sid)
    assert robot.out.wait_for(lambda line: line.count("STOP") and line.startswith(sid)) is not None
    for name, values in (
        ("the stop message at a robot's client", to_robot),
        ("paused on the other stream", to_stream),
    ):
        ordered = sorted(values)
        print(f"emergency stop -> {name}: p50 {ordered[9]:.1f} ms, p99 {ordered[-1]:.1f} ms over 20")
