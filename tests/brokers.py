"""Broker fixtures: the real Mosquitto, a Mosquitto of the test's own, the reference robot, a probe.

``mqtt_url`` is the broker at 127.0.0.1:1883 (``SPARC_TEST_MQTT`` to move it); ``own_broker`` runs
``mosquitto -p <free port>`` for one test, which may stop and start it again on the same port (or
freeze it: ``pause``/``resume``). Both skip when there is no broker, unless ``REQUIRE_MQTT=1``
makes that a failure. ``reference_robot(*args)`` starts ``examples/robot.py`` and returns once it
printed ``ready``. ``MqttProbe`` is a plain client for a test's side of the conversation.
Register them in a folder's conftest.py with ``from tests.brokers import ...``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import paho.mqtt.client as mqtt
import pytest
from paho.mqtt.enums import CallbackAPIVersion

from tests.conftest import required

MQTT_ADDRESS = os.environ.get("SPARC_TEST_MQTT", "127.0.0.1:1883")
ROBOT = Path(__file__).resolve().parent.parent / "examples" / "robot.py"
WAIT_S = 10.0


def unavailable(message: str) -> None:
    """Skip, or fail under REQUIRE_MQTT=1."""
    if required("mqtt"):
        pytest.fail(message + " and REQUIRE_MQTT=1")
    pytest.skip(message)


def answers(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=2):
            return True
    except OSError:
        return False


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def unique_prefix() -> str:
    """A topic prefix of a test's own (the shared broker serves other tests and people)."""
    return f"test-{uuid.uuid4().hex[:10]}"


@pytest.fixture
def mqtt_url() -> str:
    """The real broker's URL, or skip (fail under REQUIRE_MQTT=1)."""
    host, port = MQTT_ADDRESS.rsplit(":", 1)
    if not answers(host, int(port)):
        unavailable(
            f"no MQTT broker answers at {MQTT_ADDRESS} (start: mosquitto -d -c /etc/mosquitto/mosquitto.conf)"
        )
    return f"mqtt://{MQTT_ADDRESS}"


class Lines:
    """A process's output, read by a thread, that a test can wait on."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream: Any) -> None:
        for line in stream:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()

    def wait_for(self, predicate: Callable[[str], bool], timeout: float = WAIT_S) -> str | None:
        """The first line that satisfies ``predicate``, waiting up to ``timeout``; else None."""
        with self._cond:
            found: list[str] = []

            def seen() -> bool:
                found[:] = [line for line in self.lines if predicate(line)]
                return bool(found)

            return found[0] if self._cond.wait_for(seen, timeout) else None

    def text(self) -> str:
        with self._cond:
            return "\n".join(self.lines)

    def close(self) -> None:
        """After the process ended: read to the end, then close the pipe."""
        self._thread.join(timeout=WAIT_S)
        self.stream.close()


class OwnBroker:
    """``mosquitto -p PORT`` as a subprocess; ``stop()`` and ``start()`` keep the port."""

    def __init__(self, binary: str, port: int) -> None:
        self.binary, self.port = binary, port
        self.url = f"mqtt://127.0.0.1:{port}"
        self.process: subprocess.Popen[str] | None = None
        self.log: Lines | None = None

    def start(self) -> None:
        assert self.process is None, "already running"
        self.process = subprocess.Popen(
            [self.binary, "-p", str(self.port)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        self.log = log = Lines(self.process.stderr)
        if log.wait_for(lambda line: line.endswith(" running")) is None:
            self.stop()
            pytest.fail(f"mosquitto did not start on port {self.port}:\n{log.text()}")

    def stop(self) -> None:
        """Take the broker away (its clients see the connection drop)."""
        if self.process is None:
            return
        self.resume()
        self.process.terminate()
        try:
            self.process.wait(timeout=WAIT_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        if self.log is not None:
            self.log.close()
        self.process = self.log = None

    def pause(self) -> None:
        """Freeze the broker: connections stay open, nothing is answered."""
        assert self.process is not None
        self.process.send_signal(signal.SIGSTOP)

    def resume(self) -> None:
        if self.process is not None:
            self.process.send_signal(signal.SIGCONT)


def mosquitto_binary() -> str | None:
    return shutil.which("mosquitto") or next(
        (p for p in ("/usr/sbin/mosquitto", "/usr/local/sbin/mosquitto") if os.access(p, os.X_OK)), None
    )


@pytest.fixture
def own_broker() -> Iterator[OwnBroker]:
    """A Mosquitto of the test's own on a free port, stopped at teardown."""
    binary = mosquitto_binary()
    if binary is None:
        unavailable("the mosquitto binary is not installed (apt-get install mosquitto)")
        raise AssertionError  # unreachable: skip and fail raise
    broker = OwnBroker(binary, free_port())
    broker.start()
    try:
        yield broker
    finally:
        broker.stop()


class RobotProcess:
    """A running ``examples/robot.py``: its output lines and a clean stop."""

    def __init__(self, args: list[str]) -> None:
        self.args = args
        self.process = subprocess.Popen(
            [sys.executable, "-u", str(ROBOT), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.out = Lines(self.process.stdout)
        self.err = Lines(self.process.stderr)

    def stop(self) -> int:
        """SIGTERM, then the exit code (killed after a while if it does not go)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=WAIT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.out.close()
        self.err.close()
        return self.process.returncode


@pytest.fixture
def reference_robot() -> Iterator[Callable[..., RobotProcess]]:
    """``start(*args)`` runs the reference robot and returns once it is subscribed."""
    robots: list[RobotProcess] = []

    def start(*args: str) -> RobotProcess:
        robot = RobotProcess(list(args))
        robots.append(robot)
        if robot.out.wait_for(lambda line: line == "ready") is None:
            robot.stop()
            pytest.fail(f"the reference robot did not get ready:\n{robot.out.text()}\n{robot.err.text()}")
        return robot

    yield start
    for robot in robots:
        robot.stop()


class MqttProbe:
    """A test's own client: subscribe and collect, wait for N messages, publish JSON."""

    def __init__(self, url: str) -> None:
        host, port = url.removeprefix("mqtt://").rsplit(":", 1)
        self.messages: list[tuple[str, bytes]] = []
        self.arrived: list[float] = []
        """When each message of :attr:`messages` arrived (``time.time()``)."""
        self._cond = threading.Condition()
        self._acked: set[int] = set()
        self._client = mqtt.Client(CallbackAPIVersion.VERSION2, protocol=mqtt.MQTTv311)
        self._client.on_message = self._message
        self._client.on_subscribe = lambda _c, _u, mid, _r, _p: self._ack(mid)
        self._client.connect(host, int(port), keepalive=10)
        self._client.loop_start()

    def _ack(self, mid: int) -> None:
        with self._cond:
            self._acked.add(mid)
            self._cond.notify_all()

    def _message(self, _c: Any, _u: Any, message: mqtt.MQTTMessage) -> None:
        with self._cond:
            self.messages.append((message.topic, bytes(message.payload)))
            self.arrived.append(time.time())
            self._cond.notify_all()

    def subscribe(self, topic: str) -> None:
        """Subscribe (QoS 1) and return once the broker granted it."""
        _, mid = self._client.subscribe(topic, qos=1)
        with self._cond:
            assert self._cond.wait_for(lambda: mid in self._acked, WAIT_S), f"no SUBACK for {topic}"

    def wait_for(self, n: int, topic: str | None = None, timeout: float = WAIT_S) -> list[dict[str, Any]]:
        """The first ``n`` JSON payloads (on ``topic``, if given); fails after ``timeout``."""
        with self._cond:
            if not self._cond.wait_for(lambda: len(self._on(topic)) >= n, timeout):
                pytest.fail(
                    f"{len(self._on(topic))} of {n} messages on {topic or 'any topic'}: {self.messages}"
                )
            return [json.loads(body) for body in self._on(topic)[:n]]

    def payloads(self, topic: str | None = None) -> list[dict[str, Any]]:
        """Every JSON payload so far (on ``topic``, if given)."""
        with self._cond:
            return [json.loads(body) for body in self._on(topic)]

    def arrivals(self, topic: str | None = None) -> list[float]:
        """When each message (on ``topic``, if given) arrived, in order."""
        with self._cond:
            return [at for (t, _b), at in zip(self.messages, self.arrived, strict=True) if topic in (None, t)]

    def _on(self, topic: str | None) -> list[bytes]:
        return [body for t, body in self.messages if topic is None or t == topic]

    def publish(self, topic: str, payload: Any) -> None:
        """Publish ``payload`` as JSON (QoS 1), acknowledged."""
        self.publish_raw(topic, json.dumps(payload).encode())

    def publish_raw(self, topic: str, body: bytes) -> None:
        info = self._client.publish(topic, body, qos=1)
        info.wait_for_publish(WAIT_S)
        assert info.is_published(), f"no PUBACK for {topic}"

    def close(self) -> None:
        self._client.disconnect()
        self._client.loop_stop()


@pytest.fixture
def mqtt_probe() -> Iterator[Callable[[str], MqttProbe]]:
    """``probe(url)`` connects a probe to the broker at ``url``; all are closed at teardown."""
    probes: list[MqttProbe] = []

    def make(url: str) -> MqttProbe:
        probes.append(MqttProbe(url))
        return probes[-1]

    yield make
    for probe in probes:
        probe.close()
