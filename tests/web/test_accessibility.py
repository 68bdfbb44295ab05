"""axe-core on every page (no serious or critical violation), no sideways scroll at 390 px,
the live page usable on a phone, a tablet and at 200 % zoom, focus and contrast by hand.

axe-core comes with ``axe-playwright-python`` (the test extra); it is injected into each page.
"""

from __future__ import annotations

import pytest

from app.client import SupervisorClient
from app.server import ServerThread
from tests.web.browsing import (
    DESKTOP,
    PHONE,
    TABLET,
    ZOOM_200,
    Browser,
    Page,
    bottom,
    browser,
    context,
    expect,
    new_page,
    new_session,
    open_live,
    page,
    page_width,
    serious_violations,
)

pytestmark = pytest.mark.browser
FIXTURES = (browser, context, page)  # from tests.web.browsing

#: Swagger UI's own markup nests controls (an operation's summary is a button holding buttons);
#: that is in the vendored bundle, not in a page of ours.
SWAGGER_OWN = frozenset({"nested-interactive"})


def sessions(server: ServerThread) -> dict[str, str]:
    """One session in each state the audit visits, with some history."""
    with SupervisorClient(server.url) as api:
        running = new_session(server, name="Running", learner="sparc", countdown_s=30.0)
        for _ in range(12):
            p = api.proposal(running)
            api.decide(running, p["proposal_id"], None)
        paused = new_session(server, name="Paused")
        api.pause(paused)
        ended = new_session(server, name="Ended", countdown_s=None, learner="random")
        for _ in range(60):  # enough rows for the table to scroll
            api.decide(ended, api.proposal(ended)["proposal_id"], "waving")
        api.end(ended)
        for i in range(4):
            new_session(server, name=f"Another session with a long name, number {i}", child="low")
    return {"running": running, "paused": paused, "ended": ended}


PAGES = ["/", "/sessions/{running}", "/sessions/{paused}", "/sessions/{ended}/review"]


@pytest.mark.parametrize("path", PAGES)
def test_no_serious_accessibility_violation(page: Page, live_server: ServerThread, path: str) -> None:
    ids = sessions(live_server)
    page.goto(live_server.url + path.format(**ids))
    if "{running}" in path:
        expect(page.locator("#conn")).to_have_text("live")
    assert serious_violations(page) == []


def test_the_observer_page_has_no_serious_accessibility_violation(
    page: Page, live_server: ServerThread
) -> None:
    with SupervisorClient(live_server.url) as api:
        world = {"source": "observed", "robot": {"kind": "operator"}, "coach": False}
        sid = api.create_session(supervisor_kind="person", learner="random", seed=3, **world)["id"]
        api._call(
            "POST",
            f"/api/sessions/{sid}/observations",
            json={"performance": 0.4, "engagement": 0.6, "motivation": 0.7},
        )
    for path in (
        f"/sessions/{sid}/observe",
        f"/sessions/{sid}",
    ):  # the observer's page, the supervisor's with the world
        page.goto(live_server.url + path)
        expect(page.locator("#conn")).to_have_text("live")
        assert serious_violations(page) == [], path


def test_the_sign_in_page_as_a_stranger_sees_it(browser: Browser, live_server: ServerThread) -> None:
    ctx = browser.new_context(viewport=DESKTOP)  # not signed in
    try:
        p = ctx.new_page()
        p.goto(f"{live_server.url}/sessions/nothing-here")  # a page asks to sign in first
        expect(p).to_have_url(f"{live_server.url}/login?next=/sessions/nothing-here")
        expect(p.locator("input[name=username]")).to_be_visible()
        assert serious_violations(p) == []
    finally:
        ctx.close()


def test_no_serious_accessibility_violation_once_ended_on_the_live_page(
    page: Page, live_server: ServerThread
) -> None:
    sid = new_session(live_server)
    open_live(page, live_server, sid)
    page.once("dialog", lambda d: d.accept())
    page.click("#end")
    expect(page.locator("#pending")).to_have_attribute("data-state", "ended")
    assert serious_violations(page) == []


def test_the_api_docs_have_only_swagger_uis_own_violations(page: Page, live_server: ServerThread) -> None:
    page.goto(f"{live_server.url}/docs")
    expect(page.locator(".opblock").first).to_be_visible()
    assert page.locator("html").get_attribute("lang") == "en"
    expect(page.get_by_role("link", name="← SPARC Studio")).to_have_attribute("href", "/")
    assert serious_violations(page, allowed=SWAGGER_OWN) == []


@pytest.mark.parametrize("path", ["/", "/sessions/{running}", "/sessions/{ended}/review"])
def test_no_page_scrolls_sideways_on_a_phone(browser: Browser, live_server: ServerThread, path: str) -> None:
    ids = sessions(live_server)
    ctx, p = new_page(browser, live_server, PHONE, has_touch=True, is_mobile=True)
    try:
        p.goto(live_server.url + path.format(**ids))
        p.wait_for_load_state("networkidle") if path == "/" else p.wait_for_timeout(0)
        assert page_width(p) <= PHONE["width"]
    finally:
        ctx.close()


@pytest.mark.parametrize(
    "viewport,scale",
    [(PHONE, 1), (TABLET, 1), (ZOOM_200, 2), (DESKTOP, 1)],
    ids=["phone", "tablet", "zoom200", "desktop"],
)
def test_state_proposal_countdown_and_buttons_in_one_view(
    browser: Browser,
    live_server: ServerThread,
    viewport: dict[str, int],
    scale: int,
) -> None:
    sid = new_session(live_server, countdown_s=30.0)
    ctx, p = new_page(browser, live_server, viewport, device_scale_factor=scale)
    try:
        open_live(p, live_server, sid)
        for selector in (
            "#child .gauge-engagement",
            "#proposed-action",
            "#countdown-text",
            "#accept",
            ".overrides",
        ):
            assert bottom(p, selector) <= viewport["height"], f"{selector} is below the screen"
            expect(p.locator(selector)).to_be_in_viewport()
        assert page_width(p) <= viewport["width"]
    finally:
        ctx.close()


def test_key_hints_are_not_shown_on_a_touch_screen(browser: Browser, live_server: ServerThread) -> None:
    sid = new_session(live_server)
    ctx, p = new_page(browser, live_server, PHONE, has_touch=True, is_mobile=True)
    try:
        open_live(p, live_server, sid)
        expect(p.locator("#accept kbd")).to_be_hidden()
    finally:
        ctx.close()
    ctx, p = new_page(browser, live_server, DESKTOP)
    try:
        open_live(p, live_server, sid)
        expect(p.locator("#accept kbd")).to_be_visible()
    finally:
        ctx.close()


def _luminance(rgb: tuple[int, int, int]) -> float:
    def channel(c: int) -> float:
        x = c / 255
        return x / 12.92 if x <= 0.03928 else ((x + 0.055) / 1.055) ** 2.4

    r, g, b = (channel(c) for c in rgb)
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def contrast(a: tuple[int, int, int], b: tuple[int, int, int]) -> float:
    hi, lo = sorted((_luminance(a), _luminance(b)), reverse=True)
    return (hi + 0.05) / (lo + 0.05)


def rgb(css: str) -> tuple[int, int, int]:
    r, g, b = (int(float(x)) for x in css[css.index("(") + 1 : css.index(")")].split(",")[:3])
    return r, g, b


def test_the_focus_ring_stands_out_from_white_and_from_the_waving_border(
    page: Page, live_server: ServerThread
) -> None:
    sid = new_session(live_server)
    open_live(page, live_server, sid)
    page.focus("#choose-waving")
    page.keyboard.press("Shift+Tab")
    page.keyboard.press("Tab")  # focus by keyboard: :focus-visible
    style = page.locator("#choose-waving").evaluate(
        "e => { const s = getComputedStyle(e); return [s.outlineColor, s.outlineWidth, s.borderTopColor]; }"
    )
    ring, width, border = rgb(style[0]), float(style[1].rstrip("px")), rgb(style[2])
    assert width >= 2
    assert contrast(ring, (255, 255, 255)) >= 3
    assert contrast(ring, border) >= 3


def test_countdown_bar_and_borders_have_three_to_one(page: Page, live_server: ServerThread) -> None:
    sid = new_session(live_server, countdown_s=30.0)
    open_live(page, live_server, sid)

    def colour(selector: str, prop: str) -> tuple[int, int, int]:
        # one evaluation (find and read at once): a located element can be replaced in between
        return rgb(str(page.evaluate(f"getComputedStyle(document.querySelector({selector!r})).{prop}")))

    track = colour(".countdown", "backgroundColor")
    assert contrast(colour("#countdown-bar", "backgroundColor"), track) >= 3
    page.locator("#countdown-bar").evaluate("e => e.classList.add('low')")
    assert contrast(colour("#countdown-bar", "backgroundColor"), track) >= 3
    white = (255, 255, 255)
    for a in ("encouragement", "waving", "proposition"):
        assert contrast(colour(f"#choose-{a}", "borderTopColor"), white) >= 3, a
        fill = colour(f".score-{a} .score-fill", "backgroundColor")
        assert contrast(fill, colour(f".score-{a} .score-track", "backgroundColor")) >= 3, a
