"""What the pages show, in words: values read against the child's thresholds, steps, proposals.

The templates print these views and decide nothing; :mod:`app.web.fragments` puts them into the
live page's parts. Two rules a trainee relies on:

- **A value is never shown on the wrong side of its threshold.** Rounding 0.5989 to "0.60" put
  it visually at a 0.6 threshold it is below; :func:`shown` cuts digits towards the true side
  (and adds digits when the threshold has more of them), and every reading says its side in
  words ("below 0.6").
- **A step that went badly says why**, with the numbers the rule was judged on.
"""

from __future__ import annotations

from dataclasses import dataclass
from decimal import ROUND_FLOOR, Decimal

from app.domain import ACTION_NAMES, STATE_NAMES, Action, CountdownPolicy, DecisionKind, LearnerName, Status
from app.engine import StepRecord
from app.live.session import PendingProposal
from app.store import SessionInfo
from app.supervisor import paper_rule
from app.web.supervision import notice, wait_words, warning_lines

MINUS = "\u2212"

LEARNERS: dict[str, str] = {
    LearnerName.SPARC: "five small networks that vote; it learns from every decision and says how sure it is",
    LearnerName.PAPER: "the paper's small network, one learning step per decision",
    LearnerName.RANDOM: "proposes at random and learns nothing (the paper's baseline)",
    LearnerName.KNN: "k nearest neighbours: proposes what was done in the most similar states it kept",
    LearnerName.LOGREG: "a logistic regression refitted on the decisions, the recent ones weighted more",
    LearnerName.GP: "a Gaussian-process classifier refitted on the recent decisions (slower as they grow)",
}
"""What each learner is, in a sentence (the form and the session header say it); one per
``LearnerName`` (a test checks)."""

ACTION_WORDS: dict[str, str] = {
    Action.ENCOURAGEMENT.label: "motivating feedback: raises the child's motivation",
    Action.WAVING.label: "catches the child's attention: raises its engagement",
    Action.PROPOSITION.label: "a task: raises performance when motivation and engagement are both at or "
    "above the child's thresholds, lowers it otherwise",
}
"""What each action does to the simulated child (``docs/child-model.md``), in words."""


def number(value: float) -> str:
    """A threshold or setting as written: 0.6, 0.655, 3 (no trailing zeros)."""
    return f"{float(value):g}"


def shown(value: float, threshold: float | None = None, places: int = 2) -> str:
    """``value`` with ``places`` decimals, never on the other side of ``threshold``.

    Without a threshold it is plain rounding. With one, the digits are cut towards zero (a value
    below the threshold stays below it, one at or above stays so), with more decimals until it holds.
    """
    if threshold is None:
        return f"{value:.{places}f}"
    exact, limit = Decimal(repr(float(value))), Decimal(repr(float(threshold)))
    above = value >= threshold
    for n in range(places, 8):
        cut = exact.quantize(Decimal(1).scaleb(-n), rounding=ROUND_FLOOR)
        if (cut >= limit) == above:
            return f"{cut:.{n}f}"
    return repr(float(value))


def side(value: float, threshold: float) -> str:
    """Which side of the threshold a value is on, in the child's rule's terms."""
    return "at or above" if value >= threshold else "below"


def signed(delta: float) -> str:
    """A change, with as many decimals as it takes not to read as zero: +0.12, −0.003."""
    if abs(delta) < 5e-5:
        return "no change"
    for n in (2, 3, 4):
        if round(abs(delta), n) != 0:
            break
    return f"{'+' if delta > 0 else MINUS}{abs(delta):.{n}f}"


@dataclass(frozen=True, slots=True)
class Reading:
    """One part of the child's state as a gauge shows it."""

    name: str
    value: float
    text: str
    """The digits shown (see :func:`shown`)."""
    threshold: float | None
    side: str | None
    """``"below"`` or ``"at or above"`` the threshold (``None`` without one)."""

    @property
    def percent(self) -> float:
        return round(100 * min(1.0, max(0.0, self.value)), 2)

    @property
    def threshold_percent(self) -> float | None:
        return None if self.threshold is None else round(100 * self.threshold, 2)

    @property
    def threshold_text(self) -> str:
        return "" if self.threshold is None else number(self.threshold)

    @property
    def words(self) -> str:
        """What a screen reader and the label say: "engagement 0.59, below 0.6"."""
        if self.threshold is None:
            return f"{self.name} {self.text}"
        return f"{self.name} {self.text}, {self.side} {number(self.threshold)}"


def thresholds_of(info: SessionInfo) -> dict[str, float]:
    """The child's threshold per state name (performance has none)."""
    motivation, engagement = info.spec.thresholds
    return {"engagement": engagement, "motivation": motivation}


def readings(state: tuple[float, ...], info: SessionInfo) -> list[Reading]:
    """The three gauges for a state (performance, engagement, motivation)."""
    limits = thresholds_of(info)
    out = []
    for name, value in zip(STATE_NAMES, state, strict=True):
        t = limits.get(name)
        out.append(Reading(name, value, shown(value, t), t, None if t is None else side(value, t)))
    return out


# -- steps ------------------------------------------------------------------------------------


def verdict(step: StepRecord, *, spoken: bool = False) -> str:
    """What happened to the proposal, in a sentence (``spoken``: in a few words, for a screen reader)."""
    ran, proposed = step.executed_action.label, step.proposed_action.label
    said = {
        DecisionKind.ACCEPTED: ("Accepted: {ran} ran.", "accepted {ran}"),
        DecisionKind.OVERRIDDEN: ("You chose {ran} instead of {proposed}.", "you chose {ran}"),
        DecisionKind.TIMED_OUT: ("No response in time: the proposed {ran} ran.", "timed out, {ran} ran"),
    }
    written, short = said.get(step.decision, (f"{ran.capitalize()} ran.", "{ran} ran"))
    return (short if spoken else written).format(ran=ran, proposed=proposed)


def why(step: StepRecord, info: SessionInfo) -> str | None:
    """Why the step went badly (performance fell), in words; ``None`` when it did not."""
    before, after = step.state[0], step.state_after[0]
    if step.executed_action is not Action.PROPOSITION or after >= before:
        return None
    low = [r for r in readings(step.state, info) if r.side == "below"]
    if not low:
        return f"The proposition went wrong and performance fell ({signed(after - before)})."
    which = " and ".join(f"{r.name} was {r.text}, below {number(r.threshold or 0)}" for r in low)
    motivation, engagement = info.spec.thresholds
    better = paper_rule(step.state, motivation, engagement).label
    return (
        f"A proposition only works when motivation and engagement are both at or above the child's "
        f"thresholds; {which}, so the child got it wrong and performance fell "
        f"({signed(after - before)}). {better.capitalize()} first would have helped."
    )


@dataclass(frozen=True, slots=True)
class Change:
    name: str
    text: str
    direction: str
    """``"up"``, ``"down"`` or ``""``."""


@dataclass(frozen=True, slots=True)
class Outcome:
    """The last step as the outcome card shows it."""

    step: int
    decision: str
    verdict: str
    changes: list[Change]
    why: str | None
    bad: bool
    announcement: str


def outcome(step: StepRecord, info: SessionInfo) -> Outcome:
    """The outcome card of a step."""
    changes = []
    for name, a, b in zip(STATE_NAMES, step.state, step.state_after, strict=True):
        text = signed(b - a)
        changes.append(Change(name, text, "" if text == "no change" else ("up" if b > a else "down")))
    reason = why(step, info)
    performance = changes[0].text
    # What a screen reader hears is short: the card has the rest (the why, the other changes).
    said = f"Step {step.step}: {verdict(step, spoken=True)}. Performance {performance}."
    return Outcome(
        step.step,
        step.decision.value,
        verdict(step),
        changes,
        reason,
        reason is not None,
        f"{said} It went badly." if reason else said,
    )


@dataclass(frozen=True, slots=True)
class Recent:
    """One line of the recent-steps list."""

    step: int
    decision: str
    """"accepted", "overridden", "timed out"."""
    actions: str
    """What ran (and what was proposed, when it was overridden)."""
    intervened: bool
    bad: bool
    excluded: bool = False
    """The supervisor took back what the robot learnt from it."""


def recent(step: StepRecord, info: SessionInfo) -> Recent:
    """A step as a line of the recent-steps list."""
    ran = step.executed_action.label
    # A chosen step (Wizard-of-Oz) showed no proposal: the learner's, kept in the log, stays hidden.
    shown_proposal = step.intervened and step.decision is not DecisionKind.CHOSEN
    actions = f"{step.proposed_action.label} → {ran}" if shown_proposal else ran
    bad = why(step, info) is not None
    kind = step.decision.value.replace("_", " ")
    return Recent(step.step, kind, actions, step.intervened, bad, step.excluded)


def chart_point(step: StepRecord) -> dict[str, object]:
    """What the charts draw of a step (the page's JavaScript gets these, not HTML)."""
    chosen = step.decision is DecisionKind.CHOSEN
    return {
        "step": step.step,
        "state": dict(zip(STATE_NAMES, step.state, strict=True)),
        "state_after": dict(zip(STATE_NAMES, step.state_after, strict=True)),
        "executed_action": step.executed_action.label,
        "decision": step.decision.value,
        "intervened": step.intervened,
        "interventions": step.interventions,
        # Nothing was proposed to the operator of a chosen step (Wizard-of-Oz): the hidden
        # learner's proposals are in the log, not on the page.
        "proposed_counts": dict(
            zip(ACTION_NAMES, (0,) * len(ACTION_NAMES) if chosen else step.proposed_counts, strict=True)
        ),
    }


@dataclass(frozen=True, slots=True)
class Row:
    """A step as a row of the review's table."""

    step: int
    performance: str
    engagement: str
    motivation: str
    proposed: str
    confidence: int
    decision: str
    executed: str
    response: str
    intervened: bool


def row(step: StepRecord, info: SessionInfo) -> Row:
    """A row of the review's table: values cut as the gauges cut them."""
    p, e, m = (r.text for r in readings(step.state, info))
    rt = step.response_time_ms
    return Row(
        step.step,
        p,
        e,
        m,
        step.proposed_action.label,
        round(100 * step.confidence),
        step.decision.value.replace("_", " "),
        step.executed_action.label,
        "–" if rt is None else f"{rt:.0f} ms",
        step.intervened,
    )


# -- proposals --------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Score:
    action: str
    value: float
    text: str
    percent: float
    best: bool


@dataclass(frozen=True, slots=True)
class Proposal:
    """The pending proposal as the proposal card shows it."""

    proposal_id: str
    step: int
    action: str
    confidence_percent: int
    scores: list[Score]
    deadline: str | None
    """ISO time of the deadline (the server's clock); ``None``: it waits for a decision."""
    proposed_at: str
    countdown_s: float | None
    announcement: str
    waiting_words: str = ""
    """Why there is no countdown (when there is none)."""
    warnings: tuple[str, ...] = ()
    """What went badly before with this action in a similar state, a sentence each."""
    counting_from: str = ""
    """ISO time the countdown runs from: when a page drew it, else when it was made."""
    shown: bool = False
    """A page has said it drew the proposal (the countdown restarted then)."""

    @property
    def waits(self) -> bool:
        """No countdown runs: the proposal waits for the supervisor's decision."""
        return self.deadline is None


def proposal(p: PendingProposal, session_id: str = "") -> Proposal:
    """The proposal card of a pending proposal (``session_id``: the session it belongs to)."""
    if p.action is None:  # Wizard-of-Oz: nothing is proposed, the operator chooses
        words = "Nothing is proposed: choose the robot's action (Wizard-of-Oz)."
        return Proposal(p.proposal_id, p.step, "", 0, [], None, p.proposed_at.isoformat(), None, words, words)
    best = p.action.label
    scores = [
        Score(a, v, f"{v:+.2f}".replace("-", MINUS), round(50 * (min(1.0, max(-1.0, v)) + 1), 2), a == best)
        for a, v in zip(ACTION_NAMES, p.scores, strict=True)
    ]
    confidence = round(100 * p.confidence)
    warnings = tuple(warning_lines(p, session_id))
    if p.deadline is None:
        when = "It waits for you." if p.waits_because is None else wait_words(p)  # no countdown to hurry
    else:
        seconds = (p.deadline - p.counting_from).total_seconds()
        when = f"{number(round(seconds, 1))} seconds."
    return Proposal(
        p.proposal_id,
        p.step,
        best,
        confidence,
        scores,
        None if p.deadline is None else p.deadline.isoformat(),
        p.proposed_at.isoformat(),
        p.countdown_s,
        f"Proposes {best}, {confidence} percent sure. {when}" + (" With a warning." if warnings else ""),
        "" if p.deadline is not None else wait_words(p),
        warnings,
        p.counting_from.isoformat(),
        p.shown_at is not None,
    )


# -- the session ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Header:
    """The session bar: who, what, where it is."""

    id: str
    name: str
    status: str
    step: int
    interventions: int
    rate_percent: int
    profile: str
    motivation_threshold: str
    engagement_threshold: str
    learner: str
    learner_words: str
    seed: int
    countdown: str
    pretrained: str | None
    notice: str | None = None
    """The attention guard's newest notice, while it is recent."""

    @property
    def running(self) -> bool:
        return self.status == Status.RUNNING

    @property
    def ended(self) -> bool:
        return self.status == Status.ENDED


def header(info: SessionInfo) -> Header:
    """The session bar of a session."""
    spec = info.spec
    motivation, engagement = spec.thresholds
    countdown = "none (waits for you)" if spec.countdown_s is None else f"{number(spec.countdown_s)} s"
    if spec.countdown_policy is CountdownPolicy.SCALED and spec.countdown_s is not None:
        countdown = f"{number(spec.countdown_min_s)}–{number(spec.countdown_max_s)} s, longer when unsure"
    if spec.confirm_below > 0:
        countdown += f"; it waits for you below {round(100 * spec.confirm_below)} % confidence"
    return Header(
        info.id,
        info.name,
        info.status.value,
        info.step_count,
        info.interventions,
        round(100 * info.intervention_rate),
        spec.profile.value,
        number(motivation),
        number(engagement),
        spec.learner.value,
        LEARNERS.get(spec.learner.value, ""),
        spec.seed,
        countdown,
        spec.pretrained,
        notice(info),
    )


def world_wait(step: int | None, action: str | None, first: bool) -> str:
    """Why a running session shows no proposal: the child is not coded yet, or the action is out."""
    if first:
        return (
            "Waiting for the child's first observation: the first proposal comes once someone codes "
            "the child on the observer page."
        )
    if step is None or action is None:
        return "The world has the turn: the next proposal comes once the action is done and the child seen."
    return (
        f"The robot's turn: step {step}'s action ({action}) is out; the next proposal comes once it is done."
    )
