"""The record is what the person did: keys and pointer, the page watching, the countdown from the drawing.

In a real browser (Playwright on Debian's Chromium, a real uvicorn server): Space accepts whatever
has the focus, each step says how it was decided and whether a page watched it, a closed page
runs nothing more, and the countdown starts when the page drew the proposal.
"""

from __future__ import annotations

import time
from datetime import datetime

import pytest

from app.client import SupervisorClient
from app.server import ServerThread
from tests.web.browsing import (
    OTHER,
    Browser,
    Page,
    browser,
    context,
    expect,
    new_page,
    new_session,
    open_live,
    page,
    proposed,
)

pytestmark = pytest.mark.browser
FIXTURES = (browser, context, page)  # from tests.web.browsing


def test_space_accepts_after_a_clicked_override(page: Page, live_server: ServerThread) -> None:
    sid = new_session(live_server)
    open_live(page, live_server, sid)
    other = OTHER[proposed(page)]
    page.click(f"#choose-{other}")  # the focus is on that button now
    expect(page.locator("#pending")).to_have_attribute("data-proposal-id", f"{sid}:1")
    open_live(page, live_server, sid)
    page.focus(f"#choose-{other}")  # as after the click, whatever the swap did with the focus
    page.keyboard.press("Space")
    expect(page.locator("#step-count")).to_have_text("2")
    page.keyboard.press("3")
    expect(page.locator("#step-count")).to_have_text("3")
    with SupervisorClient(live_server.url) as api:
        log = api.steps(sid)
    assert [(s["decision"], s["input"], s["watched"]) for s in log[:2]] == [
        ("overridden", "pointer", True),
        ("accepted", "key", True),
    ]
    assert log[2]["executed_action"] == "proposition" and log[2]["input"] == "key"


def test_with_the_keys_off_space_clicks_the_focused_button(page: Page, live_server: ServerThread) -> None:
    sid = new_session(live_server)
    open_live(page, live_server, sid)
    page.uncheck("#page-keys")
    page.focus("#choose-waving")
    page.keyboard.press("Space")
    expect(page.locator("#step-count")).to_have_text("1")
    page.keyboard.press("1")  # not a key of the page any more
    with SupervisorClient(live_server.url) as api:
        log = api.steps(sid)
        assert [(s["executed_action"], s["input"]) for s in log] == [("waving", "pointer")]


def test_the_countdown_runs_from_when_the_page_drew_the_proposal(
    page: Page, live_server: ServerThread
) -> None:
    sid = new_session(live_server, countdown_s=6.0)
    with SupervisorClient(live_server.url) as api:
        made = api.proposal(sid)
    open_live(page, live_server, sid)  # waits until the page has said it drew it
    card = page.locator("#pending")
    shown_at = datetime.fromisoformat(str(card.get_attribute("data-proposed-at")))
    deadline = datetime.fromisoformat(str(card.get_attribute("data-deadline")))
    assert shown_at > datetime.fromisoformat(made["proposed_at"])
    assert (deadline - shown_at).total_seconds() == pytest.approx(6.0)  # the whole window, from then
    page.keyboard.press("Space")
    expect(page.locator("#step-count")).to_have_text("1")
    with SupervisorClient(live_server.url) as api:
        step = api.steps(sid)[0]
    decided = datetime.fromisoformat(step["decided_at"])
    assert step["response_time_ms"] == pytest.approx((decided - shown_at).total_seconds() * 1000, abs=1.0)


def test_a_closed_page_runs_nothing_and_says_so_when_opened_again(
    browser: Browser, live_server: ServerThread
) -> None:
    sid = new_session(live_server, countdown_s=6.0, guard={"pause_after_timeouts": 0})
    ctx, p = new_page(browser, live_server, {"width": 1280, "height": 800})
    try:
        open_live(p, live_server, sid)
        p.keyboard.press("Space")
        expect(p.locator("#step-count")).to_have_text("1")
        p.close()  # the tab is closed: the proposal in flight pauses at its deadline
        with SupervisorClient(live_server.url) as api:
            for _ in range(600):  # wait for it (not a timed assertion: a loaded machine is slower)
                if api.session(sid)["status"] == "paused":
                    break
                time.sleep(0.05)
        again = ctx.new_page()
        again.goto(f"{live_server.url}/sessions/{sid}")
        expect(again.locator("#status")).to_have_text("paused")
        expect(again.locator("#attention-notice")).to_contain_text("no page of the session was open")
        with SupervisorClient(live_server.url) as api:
            session, log = api.session(sid), api.steps(sid)
        assert [(s["input"], s["watched"]) for s in log] == [("key", True)]  # nothing ran after
        assert "unattended" in [n["kind"] for n in session["attention"]["notices"]]
    finally:
        ctx.close()


def test_the_progress_charts_scale_label_is_whole(page: Page, live_server: ServerThread) -> None:
    sid = new_session(live_server, countdown_s=None)
    with SupervisorClient(live_server.url) as api:
        api.decide(sid, api.proposal(sid)["proposal_id"], None, response_time_ms=1073.0)
    page.goto(f"{live_server.url}/progress")
    tick = page.locator(".top-tick").nth(1)  # the response time's chart
    expect(tick).to_have_text("1073 ms")
    inside = page.evaluate(
        """() => { const t = document.querySelectorAll('.top-tick')[1];
          const box = t.getBBox(); const vb = t.ownerSVGElement.viewBox.baseVal;
          return box.x >= vb.x && box.x + box.width <= vb.x + vb.width && box.y >= vb.y; }"""
    )
    assert inside  # drawn whole inside the chart, not clipped at its left edge
