"""The reference robot (examples/robot.py), driven through the server's own link."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from app.robot import Incoming, MqttLink
from tests.brokers import ROBOT, WAIT_S, RobotProcess, unique_prefix

Start = Callable[..., RobotProcess]


@pytest.fixture
def answers() -> queue.Queue[Incoming]:
    return queue.Queue()


@pytest.fixture
def link(mqtt_url: str, answers: queue.Queue[Incoming]) -> Iterator[MqttLink]:
    link = MqttLink(mqtt_url, on_message=answers.put)
    link.start()
    assert link.wait_connected(WAIT_S)
    yield link
    link.close()


def done(answers: queue.Queue[Incoming], n: int) -> list[dict[str, object]]:
    got = [answers.get(timeout=WAIT_S) for _ in range(n)]
    assert all(m.kind == "done" and m.error is None for m in got), got
    return [m.payload or {} for m in got]


def log_lines(path: Path, kind: str = "action") -> list[dict[str, object]]:
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    return [line for line in lines if line["kind"] == kind]


def test_each_action_is_answered_in_order_failed_every_nth_and_logged(
    mqtt_url: str, link: MqttLink, answers: queue.Queue[Incoming], reference_robot: Start, tmp_path: Path
) -> None:
    prefix, log = unique_prefix(), tmp_path / "robot.jsonl"
    robot = reference_robot(
        "--broker", mqtt_url, "--prefix", prefix, "--delay", "0", "--fail-every", "3", "--log", str(log)
    )
    link.follow(prefix, "s1")
    actions = ["waving", "proposition", "encouragement"] * 3
    for step, action in enumerate(actions, start=1):
        link.publish_action(prefix, "s1", step=step, action=action, proposal_id=f"p{step}")

    got = done(answers, len(actions))
    assert [a["step"] for a in got] == list(range(1, 10))
    assert [a["status"] for a in got] == ["done", "done", "failed"] * 3
    assert all("--fail-every 3" in str(a["detail"]) for a in got if a["status"] == "failed")
    assert robot.stop() == 0 and robot.out.wait_for(lambda line: line == "bye")

    by_step = {int(str(line["step"])): line for line in log_lines(log)}
    assert sorted(by_step) == list(range(1, 10))  # one line per action, to join on step
    for answer in got:
        line = by_step[int(str(answer["step"]))]
        assert line["status"] == answer["status"] and line["session_id"] == "s1"
        assert line["proposal_id"] == f"p{answer['step']}"
        assert str(line["received_at"]) <= str(line["answered_at"])


def test_a_stopped_action_is_never_answered(
    mqtt_url: str, link: MqttLink, answers: queue.Queue[Incoming], reference_robot: Start, tmp_path: Path
) -> None:
    prefix, log = unique_prefix(), tmp_path / "robot.jsonl"
    robot = reference_robot("--broker", mqtt_url, "--prefix", prefix, "--delay", "1", "--log", str(log))
    link.follow(prefix, "s1")
    link.publish_action(prefix, "s1", step=1, action="waving", proposal_id="p1")
    assert robot.out.wait_for(lambda line: line == "s1 step 1: waving")  # in progress
    link.publish_stop(prefix, "s1", reason="the child left", by="ann")
    assert robot.out.wait_for(lambda line: line.startswith("s1 STOP (the child left, by ann): 1"))
    link.publish_action(prefix, "s1", step=2, action="proposition", proposal_id="p2")

    # The robot answers in order: had step 1 been answered, it would have come before step 2.
    assert done(answers, 1) == [{"step": 2, "status": "done"}]
    assert [(line["step"], line["status"]) for line in log_lines(log)] == [(1, "stopped"), (2, "done")]
    (stop,) = log_lines(log, "stop")
    assert stop["reason"] == "the child left" and stop["by"] == "ann"


def test_a_redelivered_action_is_performed_once_and_answered_again_alike(
    mqtt_url: str, link: MqttLink, answers: queue.Queue[Incoming], reference_robot: Start
) -> None:
    prefix = unique_prefix()
    robot = reference_robot("--broker", mqtt_url, "--prefix", prefix, "--delay", "0", "--fail-every", "2")
    link.follow(prefix, "s1")
    link.publish_action(prefix, "s1", step=1, action="waving", proposal_id="p1")
    assert done(answers, 1) == [{"step": 1, "status": "done"}]
    link.publish_action(prefix, "s1", step=1, action="waving", proposal_id="p1")  # as a redelivery
    assert done(answers, 1) == [{"step": 1, "status": "done"}]  # not the second, failing action
    link.publish_action(prefix, "s1", step=2, action="waving", proposal_id="p2")
    assert done(answers, 1)[0]["status"] == "failed"
    robot.stop()
    assert [line for line in robot.out.lines if " step " in line] == [
        "s1 step 1: waving",
        "s1 step 2: waving",
    ]


def test_a_bad_broker_url_is_refused_with_a_clear_message() -> None:
    ran = subprocess.run(
        [sys.executable, str(ROBOT), "--broker", "http://127.0.0.1:1883"],
        capture_output=True,
        text=True,
        timeout=WAIT_S,
    )
    assert ran.returncode == 2
    assert "--broker: expected mqtt://host[:port], got 'http://127.0.0.1:1883'" in ran.stderr
