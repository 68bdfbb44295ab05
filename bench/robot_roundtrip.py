"""From ``publish_action`` to the reference robot's ``done`` heard back, over a real broker.

    python -m bench.robot_roundtrip [--broker mqtt://127.0.0.1:1883] [--actions 100]

The robot runs with ``--delay 0``, so the figure is the link's and the broker's cost (two
publishes with their PUBACKs, two process hops), not a robot's. One action at a time, as a session
sends them. Not part of ``python -m bench``: it needs a broker.
"""

from __future__ import annotations

import argparse
import queue
import statistics
import subprocess
import sys
import time
import uuid
from pathlib import Path

from app.robot import Incoming, MqttLink

ROBOT = Path(__file__).resolve().parent.parent / "examples" / "robot.py"


def measure(broker: str, actions: int) -> list[float]:
    """The round trips in milliseconds."""
    prefix = f"bench-{uuid.uuid4().hex[:8]}"
    robot = subprocess.Popen(
        [sys.executable, "-u", str(ROBOT), "--broker", broker, "--prefix", prefix, "--delay", "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    heard: queue.Queue[Incoming] = queue.Queue()
    link = MqttLink(broker, on_message=heard.put)
    try:
        assert robot.stdout is not None and robot.stdout.readline().strip() == "ready"
        link.start()
        assert link.wait_connected(10), f"no broker at {broker}"
        link.follow(prefix, "bench")
        took = []
        for step in range(actions):
            began = time.perf_counter()
            link.publish_action(prefix, "bench", step=step, action="waving", proposal_id=str(step))
            answer = heard.get(timeout=10)
            took.append((time.perf_counter() - began) * 1e3)
            assert answer.payload is not None and answer.payload["step"] == step, answer
        return took
    finally:
        link.close()
        robot.terminate()
        robot.wait(10)
        if robot.stdout is not None:
            robot.stdout.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--broker", default="mqtt://127.0.0.1:1883")
    parser.add_argument("--actions", type=int, default=100)
    args = parser.parse_args()
    took = sorted(measure(args.broker, args.actions))
    p99 = took[min(len(took) - 1, round(0.99 * (len(took) - 1)))]
    print(
        f"{len(took)} actions: p50 {statistics.median(took):.2f} ms, p99 {p99:.2f} ms, max {took[-1]:.2f} ms"
    )


if __name__ == "__main__":
    main()
