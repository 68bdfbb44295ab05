"""A study of three conditions run end to end in Chromium: a researcher creates it from a study
file, enrols two participants, follows the board, re-issues a lost link and reads the results;
two participants (one on a 390 px phone) take part by their links and never reach an expert page;
the exports join the step logs on ``session_id`` in pandas. axe-core and the page widths on every
new page, at 1,366 px and at 390 px."""

from __future__ import annotations

import io
import re

import httpx
import pandas as pd
import pytest

from app.config import Settings
from app.server import ServerThread
from tests.web.browsing import DESKTOP, PHONE, Browser, BrowserContext, Page, browser, expect, page_width
from tests.web.browsing import serious_violations as violations
from tests.web.conftest import add_user, bearer
from tests.web.test_browser_study import press_until_decided

pytestmark = pytest.mark.browser
FIXTURES = (browser,)  # from tests.web.browsing
STEPS = 3
STUDY_FILE = f"""name = "Supervising a robot"
protocol = "Supervise the robot.\\nChoose when you disagree."
participants = 2
[[conditions]]
name = "sparc"
learner = "sparc"
steps = {STEPS}
countdown_s = 30.0
[[conditions]]
name = "wizard"
learner = "wizard"
steps = {STEPS}
[[conditions]]
name = "random"
learner = "random"
steps = {STEPS}
countdown_s = 30.0
""".encode()
PASSWORD = "the researcher's long password"
#: The expert's pages a participant tries while taking part (``{s}``: their session).
EXPERT_PAGES = (
    "/progress",
    "/partials/sessions",
    "/sessions/{s}/review",
    "/sessions/{s}/replay",
    "/sessions/{s}/scorecard",
    "/sessions/{s}/map.png",
    "/sessions/{s}/export",
    "/api/progress",
    "/api/sessions/{s}/scorecard",
    "/api/sessions/{s}/steps",
)


def checked(p: Page, width: int) -> None:
    """No serious or critical axe-core violation, and nothing wider than the viewport."""
    assert violations(p) == [], p.url
    assert page_width(p) <= width, f"{p.url} is {page_width(p)} px wide at {width} px"


def researcher_context(browser: Browser, server: ServerThread, viewport: dict[str, int]) -> BrowserContext:
    ctx = browser.new_context(viewport=viewport)
    p = ctx.new_page()
    p.goto(f"{server.url}/login")
    p.fill("input[name=username]", "rita")
    p.fill("input[name=password]", PASSWORD)
    with p.expect_navigation(url=f"{server.url}/", wait_until="domcontentloaded"):
        p.click("button[type=submit]")
    p.close()
    return ctx


def participant_page(browser: Browser, link: str, viewport: dict[str, int], phone: bool) -> Page:
    ctx = browser.new_context(viewport=viewport, has_touch=phone, is_mobile=phone)
    p = ctx.new_page()
    p.set_default_timeout(15_000)
    p.goto(link)
    return p


def never_reaches_an_expert_page(p: Page, server: ServerThread) -> None:
    """Every expert URL answers 403 or 404 to the participant (their own cookie, their session)."""
    session = p.url.rsplit("/", 1)[1]
    for path in EXPERT_PAGES:
        r = p.request.get(server.url + path.format(s=session), max_redirects=0)
        assert r.status in (403, 404), f"{path}: {r.status}"
    token = p.locator("meta[name=csrf-token]").get_attribute("content") or ""
    headers = {"X-CSRF-Token": token, "Origin": server.url}
    made = p.request.post(f"{server.url}/api/sessions", data={}, headers=headers)
    assert made.status == 403, made.text()


def take_session(p: Page, server: ServerThread, key: str) -> None:
    """The session on the page, decided with one key until it ends itself; then *Continue*."""
    p.wait_for_url(re.compile(r"/sessions/[0-9a-f]+$"))
    expect(p.locator("#conn")).to_have_text("live")
    title = p.title().removesuffix(" · SPARC Studio")
    for word in ("sparc", "wizard", "random"):
        assert word not in title.lower()  # the title names neither condition nor learner
    never_reaches_an_expert_page(p, server)
    for k in range(STEPS):
        expect(p.locator("#pending")).to_have_attribute("data-proposal-id", re.compile(f":{k}$"))
        press_until_decided(p, key, k)
        assert "→" not in p.locator("#recent").inner_text() or key == " "  # a choice shows no proposal
    expect(p.locator("#pending")).to_have_attribute("data-state", "ended")
    p.click("#continue")
    expect(p.locator("#tlx-title")).to_be_visible()


def answer_tlx(p: Page, value: str) -> None:
    expect(p.locator("#tlx-title")).to_be_visible()
    p.click("#tlx-submit")  # nothing set yet: refused, naming the scales
    expect(p.locator("#tlx-problem")).to_contain_text("Mental demand, Physical demand")
    for scale in ("mental", "physical", "temporal", "performance", "effort", "frustration"):
        p.locator(f"#tlx-{scale}").fill(value)
    p.click("#tlx-submit")


def the_board(p: Page) -> dict[str, str]:
    p.reload()
    rows = p.locator("#board-table tbody tr")
    return {
        rows.nth(i).get_attribute("data-code") or "": rows.nth(i).get_attribute("data-stage") or ""
        for i in range(rows.count())
    }


def test_a_study_of_three_conditions_runs_end_to_end_in_the_browser(
    browser: Browser, live_server: ServerThread, settings: Settings
) -> None:
    token = add_user(settings, "rita", "researcher", PASSWORD)
    server = live_server
    desk = researcher_context(browser, server, DESKTOP).new_page()
    desk.set_default_timeout(15_000)
    desk.goto(f"{server.url}/studies")
    checked(desk, DESKTOP["width"])
    desk.click("#new-study")
    checked(desk, DESKTOP["width"])
    desk.set_input_files(
        "#study-file", files=[{"name": "study.toml", "mimeType": "text/plain", "buffer": STUDY_FILE}]
    )
    desk.click("#upload-submit")
    desk.wait_for_url(re.compile(r"/studies/[0-9a-f]+$"))
    sid = desk.url.rsplit("/", 1)[1]
    expect(desk.locator("#orders li")).to_have_count(6)  # three conditions: the square and its mirror
    checked(desk, DESKTOP["width"])
    links = []
    for code in ("P01", "P02"):
        desk.click("#enrol-submit")
        expect(desk.locator("#handover h2")).to_have_text(f"The link for {code}")
        expect(desk.locator("#handover svg")).to_be_visible()  # the QR code
        links.append(desk.locator("#new-link").input_value())
    checked(desk, DESKTOP["width"])

    # P01 at a desk, P02 on a phone: each meets the three conditions in their order.
    with httpx.Client(base_url=server.url, headers=bearer(token)) as api:
        board = api.get(f"/api/studies/{sid}/participants").json()
        square = api.get(f"/api/studies/{sid}").json()["orders"]
    assert [(p["participant"], p["stage"]) for p in board] == [("P01", "start"), ("P02", "start")]
    keys = {"sparc": " ", "wizard": "2", "random": " "}
    for number, (link, viewport, phone) in enumerate(((links[0], DESKTOP, False), (links[1], PHONE, True))):
        p = participant_page(browser, link, viewport, phone)
        p.wait_for_url(f"{server.url}/studies/{sid}/participate")
        checked(p, viewport["width"])
        for position, condition in enumerate(square[number], start=1):
            p.click("#start")
            if position == 1:  # the live page's bar: their name as they know it, no closed page
                expect(p.locator("nav .logout button")).to_contain_text(f"Sign out P0{number + 1} · ")
                expect(p.locator('nav a[href="/progress"]')).to_have_count(0)
            take_session(p, server, keys[condition])
            checked(p, viewport["width"])
            if phone and position == 2:
                # The phone's browser is closed at "questionnaire owed": the link is spent.
                p.context.close()
                assert the_board(desk)["P02"] == "questionnaire"
                desk.click("#link-P02")
                new_link = desk.locator("#new-link").input_value()
                assert new_link != link
                gone = participant_page(browser, link, viewport, phone)
                expect(gone.locator("h1")).to_have_text("Link not valid")
                gone.context.close()
                p = participant_page(browser, new_link, viewport, phone)
                p.wait_for_url(f"{server.url}/studies/{sid}/participate")
            answer_tlx(p, str(10 * (position + number)))
        expect(p.locator("#thanks")).to_have_text("Thank you")
        checked(p, viewport["width"])
        p.context.close()
    assert the_board(desk) == {"P01": "finished", "P02": "finished"}
    desk.goto(f"{server.url}/studies/{sid}/results")
    expect(desk.locator("#results-meta")).to_contain_text("2 participants enrolled")
    checked(desk, DESKTOP["width"])
    phone = researcher_context(browser, server, PHONE).new_page()
    for path in ("/studies", "/studies/new", f"/studies/{sid}", f"/studies/{sid}/results"):
        phone.goto(server.url + path)
        checked(phone, PHONE["width"])

    # The data joins: the results' rows with every step of their sessions, in pandas.
    with httpx.Client(base_url=server.url, headers=bearer(token)) as api:
        results = pd.read_csv(io.BytesIO(api.get(f"/api/studies/{sid}/results?format=csv").content))
        steps = pd.concat(
            pd.read_parquet(io.BytesIO(api.get(f"/api/sessions/{s}/steps?format=parquet").content))
            for s in results["session_id"]
        )
    assert len(results) == 6 and sorted(results["participant"]) == ["P01"] * 3 + ["P02"] * 3
    joined = results.merge(steps, on="session_id", suffixes=("", "_step"))
    assert len(joined) == 6 * STEPS
    assert (joined["participant"] == joined["participant_step"]).all()
    assert (joined["condition"] == joined["study_condition"]).all()
    assert set(joined.loc[joined["condition"] == "wizard", "decision"]) == {"chosen"}
    assert (
        results.set_index("session_id")["interventions"].to_dict()
        == joined.groupby("session_id")["intervened"].sum().to_dict()
    )


def test_the_people_page_is_accessible_and_fits_a_phone(
    browser: Browser, live_server: ServerThread, settings: Settings
) -> None:
    add_user(settings, "rita", "admin", PASSWORD)  # signs in as researcher_context does
    for viewport in (DESKTOP, PHONE):
        ctx = researcher_context(browser, live_server, viewport)
        p = ctx.new_page()
        p.goto(f"{live_server.url}/people")
        expect(p.locator("#people")).to_contain_text("tester")
        checked(p, viewport["width"])
        ctx.close()
