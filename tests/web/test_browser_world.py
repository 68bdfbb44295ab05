"""A real session in Chromium: the observer codes the child on the observer page, the supervisor
decides and the operator says Done on the live page; the emergency stop (Escape) on either page
pauses the session on the other, timed."""

from __future__ import annotations

import csv
import io
import json
import re
import statistics
from collections.abc import Callable
from datetime import datetime
from pathlib import Path

import pytest

from app.client import SupervisorClient
from app.config import Settings
from app.server import ServerThread
from tests.brokers import MqttProbe, RobotProcess, mqtt_probe, mqtt_url, reference_robot, unique_prefix
from tests.web.browsing import DESKTOP, Browser, BrowserContext, Page, browser, context, expect, page, watch
from tests.web.conftest import PASSWORD, add_user

pytestmark = pytest.mark.browser
FIXTURES = (browser, context, page, mqtt_probe, mqtt_url, reference_robot)  # browsing's, brokers'
OBSERVER = "olu"
#: Emergency stops timed, each way in turn.
TRIES = 20
ONE_WAY, OTHER_WAY = "observer → supervisor", "supervisor → observer"


def world_session(server: ServerThread, settings: Settings) -> str:
    """An observed child, an operator robot, given to the observer ``olu`` (a user with that role)."""
    add_user(settings, OBSERVER, "observer", PASSWORD)
    with SupervisorClient(server.url) as api:
        body = {"learner": "random", "seed": 3, "countdown_s": None, "coach": False}
        sid = str(
            api.create_session(
                supervisor_kind="person", source="observed", robot={"kind": "operator"}, **body
            )["id"]
        )
        api._call("PUT", f"/api/sessions/{sid}/observers", json={"observers": [OBSERVER]})
    return sid


def observer_page(browser: Browser, server: ServerThread, sid: str) -> tuple[BrowserContext, Page]:
    """The observer signed in (their next page is the observer page) and on it, live."""
    ctx = browser.new_context(viewport=DESKTOP)
    p = ctx.new_page()
    p.set_default_timeout(15_000)
    watch(p)
    p.goto(f"{server.url}/login?next=/sessions/{sid}/observe")
    p.fill("input[name=username]", OBSERVER)
    p.fill("input[name=password]", PASSWORD)
    with p.expect_navigation(url=f"{server.url}/sessions/{sid}/observe", wait_until="domcontentloaded"):
        p.click("button[type=submit]")
    expect(p.locator("#conn")).to_have_text("live")
    return ctx, p


def supervisor_page(page: Page, server: ServerThread, sid: str) -> None:
    page.goto(f"{server.url}/sessions/{sid}")
    expect(page.locator("#conn")).to_have_text("live")
    expect(page.locator("#live")).to_have_attribute("data-synced", "true")


def test_the_observer_codes_the_supervisor_decides_the_operator_says_done(
    page: Page, browser: Browser, live_server: ServerThread, settings: Settings
) -> None:
    sid = world_session(live_server, settings)
    supervisor_page(page, live_server, sid)
    expect(page.locator("#pending")).to_have_attribute("data-state", "world")
    expect(page.locator("#world-child")).to_contain_text("Waiting for the child's first observation")
    ctx, obs = observer_page(browser, live_server, sid)
    try:
        for key in ("a", "a", "a", "w"):  # performance 0.5 → 0.2, engagement 0.5 → 0.6
            obs.keyboard.press(key)
        expect(obs.locator("#o-performance")).to_have_text("0.20")
        expect(obs.locator("#o-engagement")).to_have_text("0.60")
        obs.click("#send")
        expect(obs.locator("#world-child")).to_contain_text("Coded by olu")
        # The supervisor sees the proposal made on it, and the observation.
        expect(page.locator("#proposed-action")).to_be_visible()
        expect(page.locator("#seen-performance")).to_have_text("0.20")
        expect(page.locator("#seen-engagement")).to_have_text("0.60")
        expect(page.locator("#accept")).to_be_enabled()
        action = str(page.locator("#proposed-action").get_attribute("data-action"))
        page.keyboard.press(" ")
        expect(page.locator("#world-action-text")).to_contain_text(
            f"The robot is performing {action} · step 0"
        )
        expect(page.locator("#pending")).to_have_attribute("data-state", "world")
        expect(obs.locator("#world-action-text")).to_contain_text(f"The robot is performing {action}")
        expect(obs.locator("#robot-done")).to_be_hidden()  # the operator's buttons are the supervisor's
        page.click("#robot-done")
        expect(page.locator("#world-action-text")).to_contain_text("waiting for the child to be observed")
        obs.locator("#mark-right").click()  # performance 0.2 → 0.3, sent at once
        expect(page.locator("#seen-performance")).to_have_text("0.30")
        expect(page.locator("#pending")).to_have_attribute("data-state", "waiting")
        expect(page.locator("#proposal-title")).to_contain_text("step 1")
        expect(page.locator("#world-action-text")).to_have_text("Nothing is out in the world.")
        expect(page.locator("#step-count")).to_have_text("1")
        with SupervisorClient(live_server.url) as api:
            step = api.steps(sid)[0]
        assert step["state_after"] == pytest.approx(
            {"performance": 0.3, "engagement": 0.6, "motivation": 0.5}
        )
    finally:
        ctx.close()


#: Kept by each page: when Escape went down (before the page's own handlers) and when #now first
#: said "paused" after that (a MutationObserver), both from the same wall clock.
TIMING = """() => {
  window.__escAt = null; window.__pausedAt = null;
  window.addEventListener("keydown", (e) => { if (e.key === "Escape") window.__escAt = Date.now(); }, true);
  new MutationObserver(() => {
    const now = document.getElementById("now");
    if (now && now.dataset.status === "paused" && window.__pausedAt === null) window.__pausedAt = Date.now();
  }).observe(document.body, { subtree: true, childList: true, attributes: true });
}"""


def test_escape_on_either_page_pauses_the_other_and_says_so(
    page: Page, browser: Browser, live_server: ServerThread, settings: Settings
) -> None:
    sid = world_session(live_server, settings)
    supervisor_page(page, live_server, sid)
    ctx, obs = observer_page(browser, live_server, sid)
    waits: dict[str, list[float]] = {ONE_WAY: [], OTHER_WAY: []}
    try:
        page.evaluate(TIMING)
        obs.evaluate(TIMING)
        with SupervisorClient(live_server.url) as api:
            for i in range(TRIES):
                pressing, other, way = (
                    (obs, page, "observer → supervisor")
                    if i % 2 == 0
                    else (page, obs, "supervisor → observer")
                )
                for p in (page, obs):
                    expect(p.locator("#status")).to_have_text("running")
                    p.evaluate("() => { window.__escAt = null; window.__pausedAt = null; }")
                pressing.locator("h1").click()  # the focus anywhere on the page
                pressing.keyboard.press("Escape")
                for p in (other, pressing):
                    expect(p.locator("#status")).to_have_text("paused")
                    expect(p.locator("#attention-notice")).to_contain_text("Emergency stop by")
                expect(page.locator("#pending")).to_have_attribute("data-state", "paused")
                pressed = pressing.evaluate("window.__escAt")
                paused = other.evaluate("window.__pausedAt")
                assert pressed is not None and paused is not None
                waits[way].append(float(paused - pressed))
                api.resume(sid)
    finally:
        ctx.close()
    every = sorted(w for ws in waits.values() for w in ws)
    p99 = every[min(len(every) - 1, round(0.99 * (len(every) - 1)))]
    print(
        f"\nemergency stop, key press → paused on the other page, {len(every)} tries: "
        f"p50 {statistics.median(every):.0f} ms, p99 {p99:.0f} ms, max {every[-1]:.0f} ms"
    )
    for way, ws in waits.items():
        print(f"  {way}: p50 {statistics.median(ws):.0f} ms over {len(ws)}")
    assert len(every) == TRIES


def robot_world_session(server: ServerThread, settings: Settings, broker: str, prefix: str) -> str:
    """An observed child, an MQTT robot on ``broker``, given to the observer ``olu``."""
    add_user(settings, OBSERVER, "observer", PASSWORD)
    robot = {"kind": "mqtt", "broker": broker, "prefix": prefix, "robot_timeout_s": 20.0}
    with SupervisorClient(server.url) as api:
        body = {"learner": "sparc", "seed": 5, "countdown_s": None, "coach": False, "settle_s": 10.0}
        sid = str(api.create_session(supervisor_kind="person", source="observed", robot=robot, **body)["id"])
        api._call("PUT", f"/api/sessions/{sid}/observers", json={"observers": [OBSERVER]})
    return sid


#: Who codes the child after each step, in turn: the observer's page, the JSON API, MQTT.
CODERS = ("observer", "api", "mqtt")
STEPS = 100


def test_a_hundred_steps_observer_sensor_supervisor_and_robot(
    page: Page,
    browser: Browser,
    live_server: ServerThread,
    settings: Settings,
    mqtt_url: str,
    reference_robot: Callable[..., RobotProcess],
    mqtt_probe: Callable[[str], MqttProbe],
    tmp_path: Path,
) -> None:
    """The issue's whole loop in browsers: the observer (Chromium) and a sensor script (the API and
    MQTT) code the child, the supervisor (Chromium, keys) decides, the reference robot performs and
    answers; every action published once and in order, every step's record right, the export joined
    to the robot's own log on ``step``."""
    prefix, log = unique_prefix(), tmp_path / "robot.jsonl"
    reference_robot("--broker", mqtt_url, "--prefix", prefix, "--delay", "0.02", "--log", str(log))
    probe = mqtt_probe(mqtt_url)
    probe.subscribe(f"{prefix}/+/action")
    sid = robot_world_session(live_server, settings, mqtt_url, prefix)
    supervisor_page(page, live_server, sid)
    ctx, obs = observer_page(browser, live_server, sid)
    overrides = {"1": "encouragement", "2": "waving", "3": "proposition"}
    try:
        obs.click("#send")  # the observer's first coding: the first proposal
        with SupervisorClient(live_server.url) as api:
            for step in range(STEPS):
                expect(page.locator("#proposal-title")).to_contain_text(f"step {step}")
                expect(page.locator("#accept")).to_be_enabled()
                key = " " if step % 4 else str(1 + step % 3)  # mostly accept, now and then a choice
                page.keyboard.press(key)
                expect(page.locator("#world-action-text")).to_contain_text(
                    "waiting for the child to be observed", timeout=20_000
                )
                coder = CODERS[step % len(CODERS)]
                state = child_after(step)
                if coder == "observer":
                    obs.keyboard.press("w" if step % 2 else "s")  # engagement up or down by 0.1
                    obs.click("#send")
                elif coder == "api":
                    api._call("POST", f"/api/sessions/{sid}/observations", json={**state, "coder": "sensor"})
                else:
                    probe.publish(f"{prefix}/{sid}/observation", {**state, "coder": "sensor"})
                if key != " ":
                    assert overrides[key]  # the key named an action
            expect(page.locator("#step-count")).to_have_text(str(STEPS))
            # The last step is complete once the proposal after it is on the page.
            expect(page.locator("#proposal-title")).to_contain_text(f"step {STEPS}")
            steps = api.steps(sid)
            export = api.export(sid, "csv").decode()
    finally:
        ctx.close()
    actions = probe.wait_for(STEPS, f"{prefix}/{sid}/action")
    assert [a["step"] for a in actions] == list(range(STEPS)) == [s["step"] for s in steps]
    assert len(probe.payloads(f"{prefix}/{sid}/action")) == STEPS  # each once
    assert [a["action"] for a in actions] == [s["executed_action"] for s in steps]
    assert [s["robot_status"] for s in steps] == ["done"] * STEPS
    assert [s["state_source"] for s in steps] == ["observer", *(CODERS[k % 3] for k in range(STEPS - 1))]
    assert {s["input"] for s in steps} == {"key"} and all(s["watched"] for s in steps)
    for s in steps:
        if CODERS[s["step"] % 3] != "observer":  # the sensor's values, as it sent them
            assert s["state_after"] == pytest.approx(child_after(s["step"]))
    for k in range(0, STEPS, 4):
        assert steps[k]["executed_action"] == overrides[str(1 + k % 3)]
    robot = {r["step"]: r for r in map(json.loads, log.read_text().splitlines()) if r["session_id"] == sid}
    rows = list(csv.DictReader(io.StringIO(export)))
    assert len(rows) == len(robot) == STEPS
    for row in rows:
        logged = robot[int(row["step"])]
        assert (logged["action"], logged["status"], logged["proposal_id"]) == (
            row["executed_action"],
            row["robot_status"],
            row["proposal_id"],
        )


def child_after(step: int) -> dict[str, float]:
    """What the sensor sees after ``step``."""
    phase = (step % 25) / 25
    return {
        "performance": round(0.2 + 0.6 * phase, 3),
        "engagement": round(0.85 - 0.5 * phase, 3),
        "motivation": round(0.3 + 0.6 * phase, 3),
    }


def test_escape_on_either_page_reaches_the_robot(
    page: Page,
    browser: Browser,
    live_server: ServerThread,
    settings: Settings,
    mqtt_url: str,
    mqtt_probe: Callable[[str], MqttProbe],
) -> None:
    """From Escape on the supervisor's or the observer's page to the ``stop`` message at a robot's
    client, 20 tries each way in turn; printed, never asserted (the same machine's clock)."""
    prefix = unique_prefix()
    sid = robot_world_session(live_server, settings, mqtt_url, prefix)
    probe = mqtt_probe(mqtt_url)
    topic = f"{prefix}/{sid}/stop"
    probe.subscribe(topic)
    supervisor_page(page, live_server, sid)
    ctx, obs = observer_page(browser, live_server, sid)
    waits: list[float] = []
    try:
        for p in (page, obs):
            p.evaluate(TIMING)
        with SupervisorClient(live_server.url) as api:
            for i in range(TRIES):
                pressing = obs if i % 2 == 0 else page
                expect(pressing.locator("#status")).to_have_text(
                    re.compile("running|paused")
                )  # no proposal yet
                pressing.evaluate("() => { window.__escAt = null; }")
                pressing.locator("h1").click()
                pressing.keyboard.press("Escape")
                stop = probe.wait_for(i + 1, topic)[-1]
                assert stop["reason"] == "emergency stop" and stop["by"] in (OBSERVER, "tester")
                pressed = pressing.evaluate("window.__escAt")
                assert pressed is not None
                waits.append(probe.arrivals(topic)[-1] * 1000 - float(pressed))
                expect(pressing.locator("#status")).to_have_text("paused")
                api.resume(sid)
    finally:
        ctx.close()
    ordered = sorted(waits)
    print(
        f"\nemergency stop, key press → the stop message at a robot's client, {len(ordered)} tries: "
        f"p50 {statistics.median(ordered):.0f} ms, p99 {ordered[-1]:.0f} ms"
    )
    assert len(ordered) == TRIES


#: Kept by the supervisor's page: when each step's proposal card was drawn (``Date.now()``).
DRAWN = """() => {
  window.__drawn = {};
  new MutationObserver(() => {
    const card = document.getElementById("pending");
    const id = card && card.dataset.proposalId;
    if (id && !(id in window.__drawn)) window.__drawn[id] = Date.now();
  }).observe(document.body, { subtree: true, childList: true, attributes: true });
}"""


def test_from_the_robots_done_to_the_next_proposal_on_the_page(
    page: Page,
    live_server: ServerThread,
    mqtt_url: str,
    reference_robot: Callable[..., RobotProcess],
    tmp_path: Path,
) -> None:
    """From the robot's ``done`` (its log's clock, the same machine's) to the next proposal's card
    drawn on the supervisor's page, 20 steps of a simulated child with an MQTT robot; printed."""
    prefix, log = unique_prefix(), tmp_path / "robot.jsonl"
    reference_robot("--broker", mqtt_url, "--prefix", prefix, "--delay", "0.02", "--log", str(log))
    robot = {"kind": "mqtt", "broker": mqtt_url, "prefix": prefix}
    with SupervisorClient(live_server.url) as api:
        sid = str(
            api.create_session(learner="sparc", seed=2, countdown_s=None, coach=False, robot=robot)["id"]
        )
    supervisor_page(page, live_server, sid)
    page.evaluate(DRAWN)
    for step in range(20):
        expect(page.locator("#proposal-title")).to_contain_text(f"step {step}")
        expect(page.locator("#accept")).to_be_enabled()
        page.keyboard.press(" ")
    expect(page.locator("#proposal-title")).to_contain_text("step 20")
    drawn = page.evaluate("window.__drawn")
    answered = {
        r["step"]: datetime.fromisoformat(r["answered_at"]).timestamp() * 1000
        for r in map(json.loads, log.read_text().splitlines())
        if r["session_id"] == sid
    }
    gaps = sorted(drawn[f"{sid}:{step + 1}"] - answered[step] for step in range(20))
    assert len(gaps) == 20 and gaps[0] > 0  # each card came after its step's done
    print(
        f"\nrobot's done → the next proposal drawn on the page: p50 {statistics.median(gaps):.0f} ms, "
        f"p99 {gaps[-1]:.0f} ms over 20"
    )
