"""The trial, replayed: a trainee supervises the simulated child in the scripted browser.

The pattern of the trial that issue 30 describes (a trainee, 109 steps, keyboard and mouse): some
steps by keyboard (Space to accept, 1 2 3 to override), some by mouse (a click on Accept or on an
action), an override clicked and then Space pressed for the steps after it (meaning Accept), and
the tab closed for gaps of 17 s and more. The trainee decides as the expert would (the child's
own rule), so every error the scorecard finds came from the page or the server, not from them.

It prints what the scorecard counts, the steps it left out and why, how the steps were decided
(where the server records it), and what the trial itself knows: which steps ran while its tab was
closed and which Space presses did not accept. It runs on a server of its own (a temporary
SQLite file, Chromium at /usr/bin/chromium) and degrades where a field does not exist (an older
checkout): such a figure says "n/a".

Run: ``.venv/bin/python -m bench.trial [--countdown 4] [--gaps 17 20 17]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from bench.common import CHROMIUM, CHROMIUM_ARGS

USER, PASSWORD = "trainee", "a long enough password"
KEY_OF = {"encouragement": "1", "waving": "2", "proposition": "3"}
#: How long the trainee looks at a proposal before answering (above the rubber-stamp floor).
LOOK_MS = 450


@dataclass
class Trial:
    """What the trial did, as it knows it."""

    sid: str = ""
    gaps: list[tuple[float, float]] = field(default_factory=list)
    """When its tab was closed: (from, to), epoch seconds."""
    space_meant_accept: list[int] = field(default_factory=list)
    """The steps at which Space was pressed meaning Accept."""
    first_views: list[str] = field(default_factory=list)
    """What the countdown said when the page first drew a proposal after each opening."""
    decided: int = 0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--countdown", type=float, default=4.0, help="the session's countdown (s)")
    parser.add_argument("--gaps", type=float, nargs="+", default=[17.0, 20.0, 17.0], help="tab closed (s)")
    parser.add_argument("--block", type=int, default=10, help="steps per block of the pattern")
    args = parser.parse_args()
    if args.countdown <= 0 or any(g <= 0 for g in args.gaps) or args.block <= 0:
        parser.error("--countdown, --gaps and --block must be positive")
    if not Path(CHROMIUM).exists():
        parser.error(f"{CHROMIUM} is missing (apt-get install -y chromium)")
    from playwright.sync_api import sync_playwright

    from app.accounts import AccountService
    from app.client import SupervisorClient
    from app.config import Settings
    from app.server import ServerThread
    from app.store import Store, open_database

    with tempfile.TemporaryDirectory() as folder:
        settings = Settings(
            database_url=f"sqlite:///{folder}/trial.db",
            graceful_shutdown_s=1.0,
            allowed_hosts=("127.0.0.1", "localhost"),
            models_dir=f"{folder}/models",
        )
        db = open_database(settings.database_url)
        db.upgrade()
        store = Store(db)
        accounts = AccountService(store, now=time.time)
        accounts.add_user(USER, "trainee", PASSWORD)
        token, _ = accounts.create_token(USER, "trial")
        store.close()
        with ServerThread(settings) as server, SupervisorClient(server.url, token=token) as api:
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
                ctx = browser.new_context(viewport={"width": 1280, "height": 900})
                sign_in(ctx, server.url)
                body = {"child": "high", "learner": "sparc", "seed": 11, "countdown_s": args.countdown}
                session = api.create_session(name="the trial, replayed", supervisor_kind="person", **body)
                trial = Trial(sid=str(session["id"]))
                run_pattern(ctx, server.url, trial, args.block, args.gaps)
                browser.close()
            api.end(trial.sid)
            report(trial, api.steps(trial.sid), api.scorecard(trial.sid), api.session(trial.sid), args)


def sign_in(ctx: Any, url: str) -> None:
    page = ctx.new_page()
    page.goto(f"{url}/login")
    page.fill("input[name=username]", USER)
    page.fill("input[name=password]", PASSWORD)
    with page.expect_navigation(url=f"{url}/", wait_until="domcontentloaded"):
        page.click("button[type=submit]")
    page.close()


def open_page(ctx: Any, url: str, trial: Trial) -> Any:
    """Open the live page, note what its countdown says at first, resume the session if it paused."""
    page = ctx.new_page()
    page.set_default_timeout(30_000)
    page.goto(f"{url}/sessions/{trial.sid}")
    page.wait_for_selector("#conn:text('live')")
    if page.locator("#status").text_content() == "running":  # what the countdown says at first sight
        said = "() => /s left/.test(document.getElementById('countdown-text')?.textContent || '')"
        page.wait_for_function(said)
        trial.first_views.append(str(page.locator("#countdown-text").text_content()).split(":")[0])
    else:  # what the page says of it, if anything
        notice = page.locator("#attention-notice")
        trial.first_views.append(
            f"paused, the page says: “{notice.text_content()}”" if notice.count() else "paused"
        )
    if page.locator("#status").text_content() == "paused":
        page.click("#pause-toggle")  # the trainee is back: resume
        page.wait_for_selector("#status:text('running')")
    page.wait_for_selector("#accept")
    return page


def expert(page: Any) -> str:
    """What the child's own rule says now (the trainee decides as the expert would)."""
    from app.supervisor import paper_rule

    track = ".gauge-{} .gauge-track"
    values = [float(page.locator(track.format(n)).get_attribute("aria-valuenow") or 0) for n in GAUGES]
    thresholds = page.locator("#live")
    m = float(thresholds.get_attribute("data-motivation-threshold") or 0)
    e = float(thresholds.get_attribute("data-engagement-threshold") or 0)
    return paper_rule(values, m, e).label


GAUGES = ("performance", "engagement", "motivation")


def pending(page: Any) -> tuple[int, str]:
    """The pending proposal's step and action, once the page shows one it can decide."""
    page.wait_for_selector("#pending[data-proposal-id] #accept")
    card = page.locator("#pending")
    step = int(str(card.get_attribute("data-proposal-id")).rsplit(":", 1)[1])
    return step, str(card.get_attribute("data-action"))


def decide(page: Any, trial: Trial, how: str) -> None:
    """One step: look, then answer as the expert would, by ``how`` (key, mouse, or space-after-click)."""
    step, proposed = pending(page)
    page.wait_for_timeout(LOOK_MS)
    wanted = expert(page)
    if how == "mouse":
        page.click("#accept" if wanted == proposed else f"#choose-{wanted}")
    elif wanted == proposed:
        trial.space_meant_accept.append(step)
        page.keyboard.press("Space")
    else:
        page.keyboard.press(KEY_OF[wanted])
    page.wait_for_function(
        "(s) => { const c = document.getElementById('pending'); return !c || c.dataset.proposalId !== s; }",
        arg=f"{trial.sid}:{step}",
    )
    trial.decided += 1


def run_pattern(ctx: Any, url: str, trial: Trial, block: int, gaps: list[float]) -> None:
    """Keyboard, mouse, an override clicked then Space, and the tab closed for each gap."""
    page = open_page(ctx, url, trial)
    for i, gap in enumerate([*gaps, None]):
        for _ in range(block):
            decide(page, trial, "key")
        for _ in range(block // 2):
            decide(page, trial, "mouse")
        # An override clicked (the focus stays on its button), then Space for the steps after it.
        step, proposed = pending(page)
        other = next(a for a in KEY_OF if a != proposed)
        page.wait_for_timeout(LOOK_MS)
        page.click(f"#choose-{other}")
        page.wait_for_function(
            "(s) => document.getElementById('pending')?.dataset.proposalId !== s", arg=f"{trial.sid}:{step}"
        )
        page.focus(f"#choose-{other}")  # as after the click, whatever the redraw did with the focus
        for _ in range(block):
            decide(page, trial, "key")
        if gap is None:
            break
        page.close()  # the tab is closed
        start = time.time()
        time.sleep(gap)
        trial.gaps.append((start, time.time()))
        page = open_page(ctx, url, trial)
        print(f"gap {i + 1}: tab closed {gap:.0f} s", flush=True)
    page.close()


def when(text: str | None) -> float | None:
    return None if not text else datetime.fromisoformat(text).timestamp()


def report(
    trial: Trial, steps: list[dict[str, Any]], card: dict[str, Any], session: dict[str, Any], args: Any
) -> None:
    """What the scorecard counts, and what the trial knows."""
    has = bool(steps) and "input" in steps[0]
    in_gap = [
        s["step"]
        for s in steps
        if (t := when(s.get("decided_at"))) is not None and any(a <= t <= b for a, b in trial.gaps)
    ]
    space = {s["step"]: s for s in steps if s["step"] in trial.space_meant_accept}
    not_accepted = [n for n, s in space.items() if s["decision"] != "accepted"]
    closed = ", ".join(f"{g:g} s" for g in args.gaps)
    print(f"\nThe trial, replayed: countdown {args.countdown:g} s, tab closed {closed}")
    print(f"steps: {len(steps)} ({trial.decided} decided by the trainee), session {session['status']}")
    print("decisions:", dict(Counter(s["decision"] for s in steps)))
    print("input:", dict(Counter(s["input"] for s in steps)) if has else "n/a (no input field)")
    print("watched:", dict(Counter(str(s["watched"]) for s in steps)) if has else "n/a (no watched field)")
    print(f"steps decided while the tab was closed: {len(in_gap)} {in_gap}")
    print(f"Space pressed meaning Accept: {len(space)}, not an accept: {len(not_accepted)} {not_accepted}")
    print("first views of the countdown:")
    for seen in trial.first_views:
        print(f"  {seen}")
    print(f"\nscorecard: {card['steps']} steps, agreement {100 * card['agreement']:.1f} %")
    for kind, listed in card["errors"].items():
        print(f"  {kind}: {len(listed)}")
    closed_wrong = [n for n in card["errors"].get("accepted_wrong", []) if n in in_gap]
    print(f"  of the accepted_wrong, ran while the tab was closed: {len(closed_wrong)}")
    median = card["accepted"]["median_ms"]
    print(f"  response time of accepts, median: {'n/a' if median is None else f'{median:.0f}'} ms")
    if "left_out" not in card:
        print("left out: n/a (the scorecard lists none)")
    elif not card["left_out"]:
        print("left out: none")
    for item in card.get("left_out", []):
        print(f"left out: {item['words']} (steps {item['steps']})")
    notices = [n["kind"] for n in (session.get("attention") or {}).get("notices", [])]
    print("notices now:", notices or "none (the session has ended)")


if __name__ == "__main__":
    main()
