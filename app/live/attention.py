"""The attention guard: rolling figures of how a supervisor decides, and when to step in.

Plain Python, fed every decided step of one session (:meth:`AttentionGuard.observe`); the live
session asks it whether proposals must wait for a choice (:attr:`asking`) and whether the session
should pause itself (:meth:`should_pause`), and shows its :meth:`figures` with the session. The
rules and their defaults are :class:`~app.domain.GuardSettings`; ``docs/supervision.md`` says why.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable

from app.domain import Attention, DecisionKind, GuardSettings, Notice, NoticeKind, Status
from app.engine import StepRecord
from app.supervisor import paper_rule


class AttentionGuard:
    """One session's guard; not thread-safe (the session's lock is held around it)."""

    def __init__(self, settings: GuardSettings, thresholds: tuple[float, float] | None) -> None:
        self.settings = settings
        self.thresholds = thresholds
        # Per decided proposal of the window: (refused, a good proposal refused, a rubber stamp).
        self._recent: deque[tuple[bool, bool, bool]] = deque(maxlen=settings.window)
        self.timeouts = 0
        self.stamps = 0
        self._stamped_at: int | None = None
        self._asking_at: int | None = None
        self.paused_at: int | None = None
        """The step after which the guard paused the session (until it is resumed)."""
        self.said: Notice | None = None
        """Why the session paused when something other than the supervisor's decisions paused it (a
        countdown that ran out with nobody there, an emergency stop, the robot), until resumed;
        stored with the paused session, so a restart shows it again."""

    @classmethod
    def of(
        cls,
        settings: GuardSettings,
        thresholds: tuple[float, float] | None,
        history: Iterable[StepRecord],
        status: Status,
    ) -> AttentionGuard:
        """A guard that has seen ``history`` (a reload); a pause it caused is remembered, a resume too."""
        guard = cls(settings, thresholds)
        last = None
        for record in history:
            guard.observe(record)
            last = record.step
        if guard.should_pause() and last is not None:
            if status is Status.PAUSED:
                guard.paused_at = last
            else:  # someone resumed it after the guard paused it
                guard.resumed()
        return guard

    def observe(self, record: StepRecord) -> None:
        """Take in one decided step."""
        s = self.settings
        refused = record.decision is DecisionKind.OVERRIDDEN
        rule = self.thresholds  # None: an observed child, whose rule nobody knows
        good = refused and rule is not None and record.proposed_action == paper_rule(record.state, *rule)
        rt = record.response_time_ms
        stamp = record.decision is DecisionKind.ACCEPTED and rt is not None and rt < s.rubber_stamp_ms
        self._recent.append((refused, good, stamp))
        self.timeouts = self.timeouts + 1 if record.decision is DecisionKind.TIMED_OUT else 0
        self.stamps = self.stamps + 1 if stamp else 0
        noticed = s.rubber_stamp_streak > 0 and self.stamps >= s.rubber_stamp_streak
        self._stamped_at = (
            (record.step if self._stamped_at is None else self._stamped_at) if noticed else None
        )
        asks = (
            s.ask_above_refusal is not None
            and len(self._recent) == s.window
            and self.refusal_rate >= s.ask_above_refusal
        )
        self._asking_at = (record.step if self._asking_at is None else self._asking_at) if asks else None

    @property
    def refusal_rate(self) -> float:
        """Share of the window's proposals that were overridden."""
        return sum(r for r, _g, _s in self._recent) / len(self._recent) if self._recent else 0.0

    @property
    def asking(self) -> bool:
        """The refusal rate is high: the next proposals wait for an explicit choice."""
        return self._asking_at is not None

    def should_pause(self) -> bool:
        """So many proposals in a row ran without an answer that nobody seems to be supervising."""
        n = self.settings.pause_after_timeouts
        return n > 0 and self.timeouts >= n

    def pausing(self, step: int) -> None:
        """The session pauses itself after ``step``."""
        self.paused_at = step

    def unattended(self, step: int) -> None:
        """The countdown of ``step`` ran out with no page open and visible and no client following."""
        self.say(
            NoticeKind.UNATTENDED,
            step,
            f"The session paused at step {step}: its countdown ran out while no page of the session "
            "was open and visible, so the robot's proposal did not run. Resume it when you are ready.",
        )

    def say(self, kind: NoticeKind, step: int, message: str) -> None:
        """Tell the supervisor why the session paused (an emergency stop, the robot), until resumed."""
        self.said = Notice(kind, step, message)

    def resumed(self) -> None:
        """The supervisor is back: time-outs count again from none."""
        self.timeouts = 0
        self.paused_at = None
        self.said = None

    def figures(self) -> Attention:
        """The rolling figures and the notices they call for."""
        return Attention(
            proposals=len(self._recent),
            refusal_rate=self.refusal_rate,
            good_refused=None if self.thresholds is None else sum(g for _r, g, _s in self._recent),
            rubber_stamps=sum(s for _r, _g, s in self._recent),
            rubber_stamp_streak=self.stamps,
            consecutive_timeouts=self.timeouts,
            asking=self.asking,
            notices=tuple(self._notices()),
        )

    def _notices(self) -> Iterable[Notice]:
        s = self.settings
        if self.paused_at is not None:
            yield Notice(
                NoticeKind.UNSUPERVISED,
                self.paused_at,
                f"Nobody seems to be supervising: {self.timeouts} proposals in a row ran without an "
                f"answer, so the session paused itself after step {self.paused_at}. "
                "Resume it when you are back.",
            )
        if self._stamped_at is not None:
            yield Notice(
                NoticeKind.RUBBER_STAMPS,
                self._stamped_at,
                f"The last {self.stamps} proposals were accepted in under {s.rubber_stamp_ms:.0f} ms each, "
                "faster than a proposal can be read. Read each one before you accept it.",
            )
        if self._asking_at is not None:
            refused = sum(r for r, _g, _s in self._recent)
            yield Notice(
                NoticeKind.ASKING,
                self._asking_at,
                f"{refused} of the last {len(self._recent)} proposals were refused, so the robot asks you to "
                "choose: its proposals wait for your accept or override, with no countdown.",
            )
        # Last: the page shows the newest notice, and this is what a person coming back must read.
        if self.said is not None:
            yield self.said
