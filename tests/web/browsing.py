"""What the browser tests share: Chromium under Playwright (sync API), pages of the app, axe-core.

Imported by the ``test_browser*.py`` and ``test_accessibility.py`` modules (``from
tests.web.browsing import ...``), which also take its fixtures. Without Chromium those modules
skip, unless ``REQUIRE_BROWSER=1`` (then they fail).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from app.client import SupervisorClient
from app.server import ServerThread
from bench.common import CHROMIUM, CHROMIUM_ARGS
from tests.conftest import required
from tests.web.conftest import PASSWORD, TESTER

# The browser and its flags (FINDINGS.md) are bench.common's, shared with the trial (bench/trial.py).
ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "test-artifacts"
#: The README's screenshots, taken by the tests (written there with UPDATE_SCREENSHOTS=1).
IMAGES = ROOT / "docs" / "img"
OTHER = {"encouragement": "waving", "waving": "proposition", "proposition": "encouragement"}
DESKTOP = {"width": 1366, "height": 768}
PHONE = {"width": 390, "height": 844}
TABLET = {"width": 768, "height": 1024}
#: 200 % zoom of a 1366×768 screen: half as many CSS pixels, each drawn twice as large.
ZOOM_200 = {"width": 683, "height": 384}

if not os.path.exists(CHROMIUM):
    if required("browser"):
        raise RuntimeError(f"REQUIRE_BROWSER=1 but {CHROMIUM} is missing: apt-get install -y chromium")
    pytest.skip(
        f"{CHROMIUM} is missing (apt-get install -y chromium); browser tests skipped", allow_module_level=True
    )

from axe_playwright_python.sync_playwright import Axe  # noqa: E402
from playwright.sync_api import Browser, BrowserContext, Locator, Page, expect, sync_playwright  # noqa: E402

__all__ = ["Browser", "BrowserContext", "Locator", "Page", "expect"]


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    # Assertions return as soon as the page is right; on a loaded machine (CI's 2 cores, or
    # several suites at once) a page can take longer than Playwright's default 5 s to get there.
    expect.set_options(timeout=15_000)
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


def sign_in(ctx: BrowserContext, server: ServerThread) -> BrowserContext:
    """Sign the browser in as the live server's trainee, through the sign-in page."""
    p = ctx.new_page()
    p.goto(f"{server.url}/login")
    p.fill("input[name=username]", TESTER)
    p.fill("input[name=password]", PASSWORD)
    with p.expect_navigation(url=f"{server.url}/", wait_until="domcontentloaded"):
        p.click("button[type=submit]")
    p.close()
    return ctx


@pytest.fixture
def context(browser: Browser, live_server: ServerThread) -> Iterator[BrowserContext]:
    ctx = sign_in(browser.new_context(viewport=DESKTOP), live_server)
    yield ctx
    ctx.close()


@pytest.fixture
def page(context: BrowserContext) -> Page:
    p = context.new_page()
    p.set_default_timeout(15_000)  # as expect(): a loaded machine is slow, not wrong
    watch(p)
    return p


#: What a page did, kept for the failure report (tests/web/conftest.py prints it when a test fails).
JOURNAL: dict[int, list[str]] = {}


def watch(p: Page) -> None:
    """Keep the page's console messages, failed requests and error answers in :data:`JOURNAL`."""
    lines = JOURNAL.setdefault(id(p), [])
    p.on("console", lambda m: lines.append(f"console {m.type}: {m.text}"))
    p.on("requestfailed", lambda r: lines.append(f"request failed: {r.method} {r.url} {r.failure}"))
    p.on("response", lambda r: r.status < 400 or lines.append(f"{r.status}: {r.request.method} {r.url}"))


def journal(p: Page) -> str:
    """The page's journal and what its notice and connection lines say now."""
    said = ""
    try:
        said = p.evaluate(
            "['notice', 'conn', 'status', 'step-count'].map(i => `${i}=`"
            " + JSON.stringify(document.getElementById(i)?.textContent)).join(' ')"
        )
    except Exception as exc:  # the page may be gone; the journal still helps
        said = f"(page not readable: {exc})"
    return "\n".join([said, *JOURNAL.get(id(p), [])[-40:]])


def new_page(
    browser: Browser, server: ServerThread, viewport: dict[str, int], **options: Any
) -> tuple[BrowserContext, Page]:
    """A page in a context of its own, signed in to ``server`` (close the context)."""
    ctx = sign_in(browser.new_context(viewport=viewport, **options), server)  # type: ignore[arg-type]
    p = ctx.new_page()
    p.set_default_timeout(15_000)  # as expect(): a loaded machine is slow, not wrong
    return ctx, p


def new_session(server: ServerThread, **kwargs: Any) -> str:
    with SupervisorClient(server.url) as api:
        body = {"child": "high", "learner": "paper", "seed": 3, "countdown_s": 20.0, **kwargs}
        return str(api.create_session(supervisor_kind="person", **body)["id"])


def open_live(page: Page, server: ServerThread, sid: str) -> None:
    page.goto(f"{server.url}/sessions/{sid}")
    expect(page.locator("#conn")).to_have_text("live")
    # The stream's first events redraw every part of the page: wait until they are in, so that a
    # test does not read an element that is being replaced.
    expect(page.locator("#live")).to_have_attribute("data-synced", "true")
    expect(page.locator("#accept")).to_be_enabled()
    # The page says it drew the proposal and its countdown starts again then: wait for that too.
    if page.locator("#pending").get_attribute("data-deadline"):
        expect(page.locator("#pending")).to_have_attribute("data-shown", "true")


def proposed(page: Page) -> str:
    return str(page.locator("#proposed-action").get_attribute("data-action"))


def step_count(page: Page) -> int:
    return int(page.locator("#step-count").inner_text())


def serious_violations(page: Page, *, allowed: frozenset[str] = frozenset()) -> list[str]:
    """axe-core's serious and critical violations on the page, one line each (rule: where)."""
    found = Axe().run(page).response["violations"]
    return [
        f"{v['id']} ({v['impact']}): {', '.join(str(n['target']) for n in v['nodes'][:5])}"
        for v in found
        if v["impact"] in ("serious", "critical") and v["id"] not in allowed
    ]


def page_width(page: Page) -> int:
    """How wide the page's content is (more than the viewport: it scrolls sideways)."""
    return int(page.evaluate("document.documentElement.scrollWidth"))


def bottom(page: Page, selector: str) -> float:
    """The y of an element's bottom edge in CSS pixels from the top of the viewport."""
    return float(page.locator(selector).evaluate("e => e.getBoundingClientRect().bottom"))


def shoot(page: Page, name: str, *, full_page: bool = False) -> Path:
    """A screenshot into test-artifacts/, and into docs/img/ (the README's) with UPDATE_SCREENSHOTS=1."""
    ARTIFACTS.mkdir(exist_ok=True)
    out = ARTIFACTS / name
    page.screenshot(path=str(out), full_page=full_page)
    if os.environ.get("UPDATE_SCREENSHOTS", "") not in ("", "0"):
        IMAGES.mkdir(parents=True, exist_ok=True)
        (IMAGES / name).write_bytes(out.read_bytes())
    return out
