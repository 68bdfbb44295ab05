"""The live page's honest states in a real browser: ended, offline and back, away from the page,
and what a screen reader hears."""

from __future__ import annotations

import re

import pytest

from app.client import SupervisorClient
from app.config import Settings
from app.server import ServerThread
from tests.web.browsing import (
    Page,
    browser,
    context,
    expect,
    new_session,
    open_live,
    page,
    proposed,
    shoot,
    step_count,
)
from tests.web.server_log import uvicorn_warnings

pytestmark = pytest.mark.browser
FIXTURES = (browser, context, page)  # from tests.web.browsing


def set_visibility(page: Page, state: str) -> int:
    """What the browser does when the tab is hidden or shown again; the step the page showed then."""
    return int(
        page.evaluate(
            """state => {
            Object.defineProperty(document, 'visibilityState', {configurable: true, get: () => state});
            Object.defineProperty(document, 'hidden', {configurable: true, get: () => state === 'hidden'});
            document.dispatchEvent(new Event('visibilitychange'));
            return Number(document.querySelector('#now').dataset.step);
            }""",
            state,
        )
    )


def test_ended_looks_ended(page: Page, live_server: ServerThread) -> None:
    sid = new_session(live_server, name="Ended from the page", countdown_s=30.0)
    open_live(page, live_server, sid)
    page.once("dialog", lambda d: d.accept())
    with page.expect_response(re.compile(r"/control$")):
        page.click("#end")
    expect(page.locator("#pending")).to_have_attribute("data-state", "ended")
    expect(page.locator("#proposal h2")).to_have_text("This session has ended")
    for gone in ("#accept", ".override", "#countdown-bar", "#countdown-text", "#pause-toggle", "#end"):
        expect(page.locator(gone)).to_have_count(0)
    expect(page.locator("#status")).to_have_text("ended")
    expect(page.locator("#conn")).to_have_text("The session has ended.")
    expect(page.locator("#conn")).to_have_class("conn conn-ended")  # not "connection lost"
    expect(page.locator("#review-link")).to_be_focused()
    shoot(page, "live-ended.png")
    page.keyboard.press("Enter")
    page.wait_for_url(re.compile(r"/review$"))


def test_paused_says_so_and_takes_no_decision(page: Page, live_server: ServerThread) -> None:
    sid = new_session(live_server)
    open_live(page, live_server, sid)
    page.click("#pause-toggle")
    expect(page.locator("#pending")).to_have_attribute("data-state", "paused")
    expect(page.locator("#accept")).to_have_count(0)
    page.keyboard.press("Space")
    page.keyboard.press("2")
    with SupervisorClient(live_server.url) as api:
        assert api.session(sid)["step"] == 0


def test_offline_is_said_and_the_page_recovers(page: Page, settings: Settings) -> None:
    server = ServerThread(settings).start()
    with uvicorn_warnings() as log:
        sid = new_session(server, countdown_s=30.0)
        open_live(page, server, sid)
        server.stop()
        assert not server.thread.is_alive()
        expect(page.locator("#conn")).to_have_text("The server stopped — reconnecting…")
        expect(page.locator("#accept")).to_have_attribute("aria-disabled", "true")
        expect(page.locator("#countdown-text")).to_contain_text("No connection")
        page.keyboard.press("Space")  # nothing is sent while there is no connection, nothing scrolls
        assert page.evaluate("window.scrollY") == 0
        shoot(page, "live-offline.png")
    assert log == []  # no "timeout graceful shutdown exceeded", no traceback
    again = ServerThread(settings, port=server.port).start()
    try:
        expect(page.locator("#conn")).to_have_text("live", timeout=20_000)
        expect(page.locator("#accept")).not_to_have_attribute("aria-disabled", "true")
        expect(page.locator("#notice")).to_have_text("")
        assert step_count(page) == 0
        page.keyboard.press("Space")
        expect(page.locator("#step-count")).to_have_text("1")
    finally:
        again.stop()


def test_leaving_the_page_pauses_and_coming_back_says_so(page: Page, live_server: ServerThread) -> None:
    sid = new_session(live_server)
    open_live(page, live_server, sid)
    expect(page.locator("#pause-when-hidden")).to_be_checked()
    set_visibility(page, "hidden")
    expect(page.locator("#status")).to_have_text("paused")
    set_visibility(page, "visible")
    expect(page.locator("#away")).to_be_visible()
    expect(page.locator("#away-text")).to_contain_text("no step ran")
    expect(page.locator("#away-text")).to_contain_text("The session paused when you left")
    page.click("#away-ok")
    expect(page.locator("#away")).to_be_hidden()


def test_a_hidden_page_runs_nothing_and_says_so_on_return(page: Page, live_server: ServerThread) -> None:
    sid = new_session(live_server, countdown_s=3.0)
    open_live(page, live_server, sid)
    page.uncheck("#pause-when-hidden")  # kept for this session in this browser
    left_at = set_visibility(page, "hidden")
    # Nobody sees it: the server pauses at the deadline instead of running the proposal.
    expect(page.locator("#status")).to_have_text("paused")
    back_at = set_visibility(page, "visible")
    assert back_at == left_at
    assert "no step ran" in page.locator("#away-text").inner_text()
    expect(page.locator("#attention-notice")).to_contain_text("no page of the session was open and visible")
    page.reload()
    expect(page.locator("#pause-when-hidden")).not_to_be_checked()


def test_a_screen_reader_hears_each_proposal_and_outcome_once(page: Page, live_server: ServerThread) -> None:
    sid = new_session(live_server, countdown_s=30.0)
    open_live(page, live_server, sid)
    assert page.locator("#outcome-title").evaluate("e => e.closest('[aria-live]')") is None
    page.evaluate(
        """window.heard = [];
        const regions = document.querySelectorAll('[aria-live], [role=status], [role=alert]');
        // One callback per swap: each region that changed in it is one announcement.
        const seen = new MutationObserver((changes) => {
          const changed = new Set();
          for (const c of changes) {
            const node = c.target.nodeType === 1 ? c.target : c.target.parentElement;
            changed.add(node.closest('[aria-live], [role=status], [role=alert]'));
          }
          for (const r of changed) {
            if (r && r.textContent.trim()) window.heard.push([r.id, r.textContent.trim()]);
          }
        });
        regions.forEach((r) => seen.observe(r, {childList: true, characterData: true, subtree: true}));"""
    )
    with SupervisorClient(live_server.url) as api:
        for _ in range(3):
            p = api.proposal(sid)
            api.decide(sid, p["proposal_id"], None)
    expect(page.locator("#step-count")).to_have_text("3")
    page.wait_for_function("() => window.heard.filter(h => h[0] === 'say-proposal').length >= 3")
    heard = page.evaluate("window.heard")
    by_region: dict[str, list[str]] = {}
    for region, text in heard:
        by_region.setdefault(region, []).append(text)
    assert set(by_region) == {"say-proposal", "say-outcome"}, heard
    assert len(by_region["say-outcome"]) == 3 and len(by_region["say-proposal"]) == 3
    action = proposed(page)
    last = by_region["say-proposal"][-1]
    assert re.fullmatch(
        rf"Proposes {action}, \d+ percent sure\. 30 seconds\.",
        last,
    )
    assert by_region["say-outcome"][0].startswith("Step 0: accepted ")
    # Short enough to hear within a countdown: the step's outcome and the next proposal together.
    pairs = zip(by_region["say-outcome"], by_region["say-proposal"], strict=True)
    assert all(len(o) + len(p) <= 150 for o, p in pairs)


def test_gauges_scores_and_charts_speak(page: Page, live_server: ServerThread) -> None:
    sid = new_session(live_server, countdown_s=30.0)
    with SupervisorClient(live_server.url) as api:
        for _ in range(4):
            api.decide(sid, api.proposal(sid)["proposal_id"], None)
    open_live(page, live_server, sid)
    meters = page.get_by_role("meter")
    expect(meters).to_have_count(6)  # three gauges, three scores
    engagement = page.locator(".gauge-engagement [role=meter]").get_attribute("aria-valuetext") or ""
    assert re.fullmatch(r"engagement \d\.\d+, (below|at or above) 0\.6", engagement)
    expect(page.locator("#chart-state")).to_have_attribute(
        "aria-label", re.compile(r"steps 0 to 3; .* interventions")
    )
    expect(page.locator("#chart-cumulative")).to_have_attribute(
        "aria-label", re.compile(r"after step 3, proposals")
    )
