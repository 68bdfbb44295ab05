"""What the live page says of the supervision features: waiting, warnings, the guard, undo."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path

from app.domain import (
    Action,
    Attention,
    Notice,
    NoticeKind,
    ProposalWarning,
    SessionSpec,
    Status,
    WaitReason,
    WarningReason,
)
from app.live.broker import Event
from app.live.session import PendingProposal
from app.store import SessionInfo
from app.web.events import page_events
from app.web.fragments import ProposalCard
from app.web.present import header, proposal
from app.web.supervision import notice, undone, wait_words, warning_lines
from app.web.views import environment

AT = datetime(2027, 1, 15, 8, tzinfo=UTC)
TEMPLATES = environment(Path(__file__).resolve().parents[2] / "templates")


def pending(
    confidence: float = 0.2,
    window_s: float | None = None,
    warnings: tuple = (),
    why: WaitReason | None = None,
) -> PendingProposal:
    deadline = None if window_s is None else AT + timedelta(seconds=window_s)
    waits = why if window_s is None else None
    state, scores = (0.4, 0.5, 0.7), (-1.0, -0.5, 0.1)
    return PendingProposal(
        "s1:40", 40, state, Action.PROPOSITION, scores, confidence, AT, deadline, window_s, warnings, waits
    )


def info(**attention: object) -> SessionInfo:
    spec = SessionSpec(name="s", learner="random", countdown_policy="scaled", confirm_below=0.3)
    att = Attention(20, 0.1, 0, 0, 0, 0, False, **attention) if attention else None  # type: ignore[arg-type]
    return SessionInfo("s1", spec, Status.RUNNING, AT, None, 40, 3, attention=att)


def test_a_waiting_proposal_says_why_it_waits() -> None:
    unsure = proposal(pending(0.2, why=WaitReason.UNSURE))
    assert unsure.waits and "unsure (confidence 20 %)" in unsure.waiting_words
    assert "will not run this by itself" in unsure.announcement
    asking = proposal(pending(0.9, why=WaitReason.ASKING))
    assert "You refused many proposals lately" in asking.waiting_words
    none = pending(0.2, why=WaitReason.NO_COUNTDOWN)
    assert (
        proposal(none).waiting_words == wait_words(none) == "No countdown: the robot waits for your decision."
    )
    counting = proposal(pending(0.2, window_s=8.0))
    assert (
        not counting.waits and counting.waiting_words == "" and counting.announcement.endswith(" 8 seconds.")
    )


def test_warnings_say_where_and_what_went_badly() -> None:
    ws = (
        ProposalWarning(31, "s1", WarningReason.OVERRIDDEN, 0.1),
        ProposalWarning(12, "older", WarningReason.PERFORMANCE_FELL, 0.2),
    )
    assert warning_lines(pending(warnings=ws), "s1") == [
        "Proposition was overridden at step 31, in a similar state.",
        "After proposition at step 12 of an earlier session, in a similar state, performance fell.",
    ]
    card = ProposalCard.of("s1", Status.RUNNING, pending(warnings=ws))
    html = card.render(TEMPLATES)
    assert html.count('class="warning"') == 2 and "overridden at step 31" in html
    assert card.proposal is not None
    # A screen reader hears that there is one (short: the countdown runs); the card says what it is.
    assert card.proposal.announcement.endswith("With a warning.")


def test_the_guards_newest_notice_shows_while_it_is_recent() -> None:
    said = Notice(NoticeKind.RUBBER_STAMPS, 35, "Five accepts in a row in under 300 ms.")
    assert notice(info(notices=(said,))) == said.message
    assert header(info(notices=(said,))).notice == said.message
    old = Notice(NoticeKind.RUBBER_STAMPS, 5, "long ago")
    assert notice(info(notices=(old,))) is None and notice(info()) is None
    assert "2–12 s, longer when unsure; it waits for you below 30 % confidence" in header(info()).countdown


def test_undoing_is_said_and_marks_the_step_in_place() -> None:
    assert undone(7, True).startswith("The robot forgets what it learnt from step 7.")
    assert "cannot forget a single step" in undone(7, False)
    from dataclasses import replace

    from app.engine import run
    from app.learner import make_learner
    from app.sim import ChildEnv
    from app.supervisor import ScriptedSupervisor

    record = replace(
        run(ChildEnv("high"), make_learner("random", seed=1), ScriptedSupervisor(), 1, 1)[0],
        excluded=True,
        exclusion_reason="slip",
    )
    fragments = page_events(Event("s1", 9, "exclusion", (record, info())), TEMPLATES)
    patch = next(f for f in fragments if f.event == "patch")
    assert 'id="recent-0"' in patch.raw_data and 'hx-swap-oob="outerHTML"' in patch.raw_data
    assert "learning undone" in patch.raw_data and "Undo learning" not in patch.raw_data
