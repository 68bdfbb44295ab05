"""The reference robot: performs the actions a SPARC Studio session sends it over MQTT.

    python examples/robot.py --broker mqtt://127.0.0.1:1883 --prefix sparc [--session ID]
        [--delay 0.3] [--say] [--fail-every N] [--log robot.jsonl]

It subscribes ``{prefix}/{session or +}/action`` and ``…/stop`` (QoS 1) and "performs" each action
(prints it; with ``--say`` speaks it with espeak-ng), one at a time in the order they came. After
``--delay`` seconds it answers ``{"step": …, "status": "done"}`` on that session's ``done`` topic
(``failed``, with a detail, every N-th action with ``--fail-every N``). A ``stop`` abandons the
session's action in progress (and any still waiting): no answer for them. An action seen again
(the same session and step: a QoS 1 redelivery) is performed once and answered again with the same
status. It prints ``ready`` once subscribed (``subscribed again`` after each reconnection).
Topics and payloads: docs/robots.md. It needs paho-mqtt only (``pip install 'paho-mqtt>=2.1'``),
nothing of the server.
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import socket
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from datetime import UTC, datetime
from queue import Queue
from typing import Any, TextIO
from urllib.parse import urlsplit

import paho.mqtt.client as mqtt
from paho.mqtt.enums import CallbackAPIVersion


def broker_address(url: str) -> tuple[str, int]:
    """``mqtt://host[:port]`` as ``(host, port)``; ValueError says what is wrong."""
    parts = urlsplit(url)
    if parts.scheme != "mqtt" or not parts.hostname:
        raise ValueError(f"expected mqtt://host[:port], got {url!r}")
    if parts.username or parts.password or parts.path not in ("", "/") or parts.query:
        raise ValueError(f"{url!r}: no user, path or query, only mqtt://host[:port]")
    try:
        port = parts.port or 1883
    except ValueError:
        raise ValueError(f"{url!r}: the port must be a number in 1..65535") from None
    return parts.hostname, port


def now() -> str:
    return datetime.now(UTC).isoformat()


@dataclass
class Job:
    """One action: received, being performed, then answered (or abandoned by a stop)."""

    session_id: str
    step: int
    action: str
    proposal_id: str
    received_at: str
    status: str | None = None  # "done", "failed" or "stopped" once settled
    detail: str | None = None
    cancelled: threading.Event = field(default_factory=threading.Event, repr=False)


class Robot:
    """The robot's state: the jobs by (session, step), the count for --fail-every, the log.

    One worker performs the jobs one after another, in the order they came (a body does one
    thing at a time), so the answers go out in that order too.
    """

    def __init__(self, client: mqtt.Client, args: argparse.Namespace, log: TextIO | None) -> None:
        self.client = client
        self.args = args
        self.log = log
        self.lock = threading.Lock()
        self.jobs: dict[tuple[str, int], Job] = {}
        self.performed = 0
        self.ready = False
        self.queue: Queue[Job | None] = Queue()
        self.worker = threading.Thread(target=self.work, name="robot-worker", daemon=True)
        self.worker.start()
        self.voice = shutil.which("espeak-ng") if args.say else None
        if args.say and self.voice is None:
            print("--say: espeak-ng is not on PATH, so I cannot speak; printing only", file=sys.stderr)

    def topic(self, session_id: str, kind: str) -> str:
        return f"{self.args.prefix}/{session_id}/{kind}"

    # -- paho's callbacks (on its network thread) ---------------------------------------------

    def on_connect(self, client: mqtt.Client, _u: Any, _f: Any, reason: Any, _p: Any) -> None:
        if reason.is_failure:
            print(f"the broker refused the connection: {reason}", file=sys.stderr, flush=True)
            return
        sock = client.socket()
        if isinstance(sock, socket.socket):  # small packets at once: Nagle held each answer ~40 ms
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        session = self.args.session or "+"
        client.subscribe([(self.topic(session, "action"), 1), (self.topic(session, "stop"), 1)])

    def on_subscribe(self, _c: mqtt.Client, _u: Any, _mid: int, _codes: Any, _p: Any) -> None:
        if not self.ready:
            self.ready = True
            print("ready", flush=True)
        else:  # reconnected (the broker restarted, the network came back): listening again
            print("subscribed again", flush=True)

    def on_message(self, _c: mqtt.Client, _u: Any, message: mqtt.MQTTMessage) -> None:
        parts = message.topic.split("/")
        session_id, kind = parts[-2], parts[-1]
        try:
            payload = json.loads(message.payload)
            if not isinstance(payload, dict):
                raise ValueError("not a JSON object")
            if kind == "action":
                self.act(session_id, payload)
            elif kind == "stop":
                self.stop(session_id, payload)
        except (ValueError, KeyError, TypeError) as exc:
            print(f"ignored a bad {kind} on {message.topic}: {exc}", file=sys.stderr, flush=True)

    # -- the robot ----------------------------------------------------------------------------

    def act(self, session_id: str, payload: dict[str, Any]) -> None:
        step = int(payload["step"])
        with self.lock:
            job = self.jobs.get((session_id, step))
            if job is not None:  # a redelivery: performed once; answered again if it was answered
                if job.status in ("done", "failed"):
                    self.answer(job)
                return
            job = Job(session_id, step, str(payload["action"]), str(payload.get("proposal_id", "")), now())
            self.jobs[(session_id, step)] = job
            self.performed += 1
            every = self.args.fail_every
            if every and self.performed % every == 0:
                job.detail = f"failed on purpose (--fail-every {every})"
        self.queue.put(job)

    def work(self) -> None:
        while (job := self.queue.get()) is not None:
            if job.cancelled.is_set():
                continue
            print(f"{job.session_id} step {job.step}: {job.action}", flush=True)
            if self.voice is not None:
                subprocess.run([self.voice, job.action], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            if not job.cancelled.wait(self.args.delay):  # a stop cuts the action short
                self.finish(job)

    def finish(self, job: Job) -> None:
        with self.lock:
            if job.status is not None:  # stopped meanwhile
                return
            job.status = "failed" if job.detail else "done"
            self.answer(job)
            self.write(job, answered_at=now())

    def answer(self, job: Job) -> None:
        body: dict[str, Any] = {"step": job.step, "status": job.status}
        if job.detail:
            body["detail"] = job.detail
        self.client.publish(self.topic(job.session_id, "done"), json.dumps(body), qos=1)

    def stop(self, session_id: str, payload: dict[str, Any]) -> None:
        with self.lock:
            stopped = [j for j in self.jobs.values() if j.session_id == session_id and j.status is None]
            for job in stopped:
                job.status = "stopped"
                job.cancelled.set()
                self.write(job, answered_at=None)
            self.record({"kind": "stop", "session_id": session_id, "received_at": now(), **payload})
        steps = ", ".join(str(j.step) for j in stopped) or "nothing in progress"
        print(f"{session_id} STOP ({payload.get('reason')}, by {payload.get('by')}): {steps}", flush=True)

    def write(self, job: Job, *, answered_at: str | None) -> None:
        self.record(
            {
                "kind": "action",
                "session_id": job.session_id,
                "step": job.step,
                "action": job.action,
                "proposal_id": job.proposal_id,
                "received_at": job.received_at,
                "answered_at": answered_at,
                "status": job.status,
            }
        )

    def record(self, line: dict[str, Any]) -> None:
        if self.log is not None:
            self.log.write(json.dumps(line) + "\n")
            self.log.flush()

    def shut(self) -> None:
        with self.lock:
            for job in self.jobs.values():
                job.cancelled.set()
        self.queue.put(None)
        self.worker.join(timeout=5)


def arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--broker", default="mqtt://127.0.0.1:1883", help="mqtt://host[:port]")
    parser.add_argument("--prefix", default="sparc", help="the topics' prefix (default sparc)")
    parser.add_argument("--session", help="one session's id (default: every session)")
    parser.add_argument("--delay", type=float, default=0.3, help="seconds to perform an action")
    parser.add_argument("--say", action="store_true", help="speak each action with espeak-ng")
    parser.add_argument("--fail-every", type=int, default=0, metavar="N", help="answer failed every N-th")
    parser.add_argument("--log", help="append one JSON line per action (and per stop) to this file")
    args = parser.parse_args(argv)
    try:
        args.host, args.port = broker_address(args.broker)
    except ValueError as exc:
        parser.error(f"--broker: {exc}")
    if args.delay < 0 or args.fail_every < 0:
        parser.error("--delay and --fail-every cannot be negative")
    return args


def main(argv: list[str] | None = None) -> int:
    args = arguments(argv)
    log = open(args.log, "a", encoding="utf-8") if args.log else None  # noqa: SIM115 - closed below
    client = mqtt.Client(CallbackAPIVersion.VERSION2, protocol=mqtt.MQTTv311)
    robot = Robot(client, args, log)
    client.on_connect = robot.on_connect
    client.on_subscribe = robot.on_subscribe
    client.on_message = robot.on_message
    client.reconnect_delay_set(min_delay=1, max_delay=5)
    quit_ = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: quit_.set())
    client.connect_async(args.host, args.port, keepalive=10)
    client.loop_start()
    try:
        quit_.wait()
    finally:
        robot.shut()
        client.disconnect()
        client.loop_stop()
        if log is not None:
            log.close()
    print("bye", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
