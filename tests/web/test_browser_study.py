"""A participant's path in a real browser: the one-time link, the instructions, two sessions
(Wizard-of-Oz and SPARC, in the Latin square's order), two NASA-TLX forms, the thank-you page;
closing the tab mid-session comes back to the same session."""

from __future__ import annotations

import re
from datetime import UTC, datetime

import httpx
import pytest

from app.config import Settings
from app.server import ServerThread
from tests.web.browsing import Browser, Page, browser, expect, serious_violations
from tests.web.conftest import add_user, bearer

pytestmark = pytest.mark.browser
FIXTURES = (browser,)  # from tests.web.browsing
STEPS = 5
STUDY = {
    "name": "Browser study",
    "protocol": "Supervise the robot.\nChoose when you disagree.",
    "participants": 2,
    "conditions": [
        {"name": "sparc", "learner": "sparc", "child": "high", "steps": STEPS, "countdown_s": 30.0},
        {"name": "wizard", "learner": "wizard", "child": "high", "steps": STEPS},
    ],
}
ANSWERS = ({"mental": "30", "effort": "60"}, {"mental": "70", "frustration": "15"})
#: A participant's computer whose clock is a year behind: the times the study keeps are the server's.
YEAR_BEHIND = """(() => {
  const Real = Date, off = -365 * 86400000;
  class Behind extends Real {
    constructor(...a) { if (a.length) super(...a); else super(Real.now() + off); }
    static now() { return Real.now() + off; }
  }
  window.Date = Behind;
})();"""


def press_until_decided(page: Page, key: str, step: int, tries: int = 3) -> None:
    """Press the key until step ``step`` is decided: a press that lands while the card is being
    redrawn reaches a button that is leaving the page (htmx sends nothing for it); pressing again
    on the same proposal is safe (an identical repeat is answered with the same outcome)."""
    for attempt in range(tries):
        page.keyboard.press(key)
        try:
            expect(page.locator("#step-count")).to_have_text(str(step + 1), timeout=5_000)
            return
        except AssertionError:
            if attempt == tries - 1:
                raise


def decide_by_keys(page: Page, key: str) -> None:
    """Decide every step of the session on the page with one key, until it ends itself."""
    expect(page.locator("#conn")).to_have_text("live")
    for k in range(int(page.locator("#step-count").inner_text()), STEPS):
        # The next proposal must be shown before the next key: the step can come first.
        expect(page.locator("#pending")).to_have_attribute("data-proposal-id", re.compile(f":{k}$"))
        press_until_decided(page, key, k)
    expect(page.locator("#pending")).to_have_attribute("data-state", "ended")


def answer_tlx(page: Page, values: dict[str, str]) -> None:
    """Set the given scales, be told the others are not set, then set them (to 50) too."""
    expect(page.locator("#tlx-title")).to_be_visible()
    assert serious_violations(page) == []
    for scale in ("mental", "physical", "temporal", "performance", "effort", "frustration"):
        expect(page.get_by_label(re.compile(scale.capitalize()))).to_have_value("50")
    for scale, value in values.items():
        page.locator(f"#tlx-{scale}").fill(value)
    page.click("#tlx-submit")
    expect(page.locator("#tlx-problem")).to_contain_text("Physical demand")
    for scale in ("mental", "physical", "temporal", "performance", "effort", "frustration"):
        if scale not in values:
            page.locator(f"#tlx-{scale}").fill("50")
    page.click("#tlx-submit")


def test_a_participant_goes_through_the_study_by_link(
    browser: Browser, live_server: ServerThread, settings: Settings
) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    with httpx.Client(base_url=live_server.url, headers=researcher) as api:
        study = api.post("/api/studies", json=STUDY).json()
        sid = study["id"]
        first = api.post(f"/api/studies/{sid}/participants", json={}).json()
        second = api.post(f"/api/studies/{sid}/participants", json={}).json()
    # The balanced Latin square of two conditions: P01 sparc then wizard, P02 wizard then sparc.
    assert (first["code"], first["order"]) == ("P01", ["sparc", "wizard"])
    assert (second["code"], second["order"]) == ("P02", ["wizard", "sparc"])

    began = datetime.now(UTC)
    ctx = browser.new_context()
    ctx.add_init_script(YEAR_BEHIND)
    page = ctx.new_page()
    page.set_default_timeout(15_000)
    page.goto(second["link"])
    page.wait_for_url(f"{live_server.url}/studies/{sid}/participate")
    expect(page.locator("#protocol")).to_contain_text("Choose when you disagree.")
    expect(page.locator("#next-what")).to_contain_text(f"session 1 of 2 ({STEPS} steps)")
    assert serious_violations(page) == []
    page.click("#start")
    page.wait_for_url(re.compile(r"/sessions/[0-9a-f]+$"))
    wizard_url = page.url
    # Session 1 is the Wizard-of-Oz condition: no proposal, only the choices.
    expect(page.locator("#pending")).to_have_attribute("data-state", "choosing")
    expect(page.locator("#accept")).to_have_count(0)
    expect(page.locator("#conn")).to_have_text("live")
    expect(page.locator("#pending")).to_have_attribute("data-proposal-id", re.compile(":0$"))
    press_until_decided(page, "1", 0)
    # Closing the tab and coming back: the same session, where it was.
    page.close()
    page = ctx.new_page()
    page.set_default_timeout(15_000)
    page.goto(f"{live_server.url}/studies/{sid}/participate")
    page.wait_for_url(wizard_url)
    expect(page.locator("#step-count")).to_have_text("1")
    decide_by_keys(page, "2")
    page.click("#continue")
    answer_tlx(page, ANSWERS[0])
    expect(page.locator("#next-what")).to_contain_text("session 2 of 2")
    expect(page.locator("#protocol")).to_have_count(0)
    page.click("#start")
    page.wait_for_url(re.compile(r"/sessions/[0-9a-f]+$"))
    # Session 2 is SPARC: a proposal with its countdown; Space accepts.
    expect(page.locator("#accept")).to_be_visible()
    decide_by_keys(page, " ")
    page.click("#continue")
    answer_tlx(page, ANSWERS[1])
    expect(page.locator("#thanks")).to_have_text("Thank you")
    page.goto(f"{live_server.url}/studies/{sid}/participate")  # still the end, on a reload
    expect(page.locator("#thanks")).to_be_visible()
    ctx.close()

    with httpx.Client(base_url=live_server.url, headers=researcher) as api:
        rows = api.get(f"/api/studies/{sid}/results").json()["rows"]
        reused = httpx.get(second["link"], follow_redirects=False)
    assert [(r["participant"], r["position"], r["condition"]) for r in rows] == [
        ("P02", 1, "wizard"),
        ("P02", 2, "sparc"),
    ]
    assert [r["steps"] for r in rows] == [STEPS, STEPS]
    assert rows[0]["intervention_ratio"] == 1.0 and rows[1]["interventions"] == 0  # every proposal accepted
    assert (rows[0]["tlx_mental"], rows[0]["tlx_effort"], rows[0]["tlx_physical"]) == (30, 60, 50)
    assert (rows[1]["tlx_mental"], rows[1]["tlx_frustration"]) == (70, 15)
    # When each scale was set, on the server's clock (the browser's is a year behind), in the order
    # the participant set them: the ones they chose first, then the ones the form asked for.
    ended = datetime.now(UTC)
    for row, answers in zip(rows, ANSWERS, strict=True):
        when = {k: datetime.fromisoformat(v) for k, v in row["tlx_set_at"].items()}
        assert len(when) == 6 and all(began <= t <= ended for t in when.values()), when
        assert max(when[k] for k in answers) <= min(t for k, t in when.items() if k not in answers)
    assert reused.status_code == 404  # the link worked once
