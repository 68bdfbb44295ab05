"""A study's protocol, run: create it, enrol participants, hand each their next session, take
their questionnaires, and say where each one is (``docs/studies.md``).

A participant's path: (the practice, position 0, if the study has one) → the session of their
first condition (position 1) → its questionnaire → … → finished. Where they are is read off the
stored study sessions and questionnaires every time, so a participant who closed the tab (or a
server that restarted) carries on where they were: a running session is handed back (a paused
one resumed), an owed questionnaire is asked for.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from app.accounts.hashing import digest, new_secret
from app.domain import Status
from app.live.errors import Conflict
from app.live.service import LiveService
from app.store import SessionInfo, Store
from app.store.studies import NewLink, Participant, Questionnaire, StudyConflict, StudyRecord, StudySession
from app.studies.design import StudyDesign, StudyError, code_of, from_dict, spec_of
from app.studies.live import StudySteps

#: A participant's one-time link works this long (it is spent when used).
LINK_TTL = timedelta(days=30)
PRACTICE = "practice"


class StudyFinished(Exception):
    """The participant has met every condition (HTTP 410)."""


class NotAStudySession(Exception):
    """The session is not part of a study, or is its practice (no questionnaire)."""


@dataclass(frozen=True, slots=True)
class Enrolment:
    participant: Participant
    link: str
    """Where the participant starts: a one-time link's path, or the study's page for an account."""


@dataclass(frozen=True, slots=True)
class Progress:
    """Where a participant is."""

    participant: Participant
    stage: str
    """``start`` (the next session is to be started), ``session`` (one runs), ``questionnaire``
    (one is owed), ``finished`` or ``withdrawn`` (by the researcher)."""
    position: int
    """The position of the session that runs or is owed a questionnaire, or of the next one."""
    total: int
    """The participant's conditions (the practice not counted)."""
    session: StudySession | None = None

    @property
    def condition(self) -> str | None:
        if self.stage in ("finished", "withdrawn"):
            return None
        return PRACTICE if self.position == 0 else self.participant.order[self.position - 1]


def participant_name(code: str, study_name: str) -> str:
    """How a participant's link account is shown: "P01 · the study's name" (its username is not
    a name anyone knows)."""
    return f"{code} · {study_name}"


def session_name(code: str, position: int, total: int) -> str:
    """A study session's name as the participant sees it: no condition, no learner."""
    return f"{code} · practice" if position == 0 else f"{code} · session {position} of {total}"


@dataclass(frozen=True, slots=True)
class BoardRow:
    """A participant on the researcher's board."""

    progress: Progress
    last_seen: datetime
    """The newest of: enrolled, a session started, its newest proposal, ended, a questionnaire."""


class StudyService:
    """The studies of one store, run through the live sessions."""

    def __init__(
        self,
        store: Store,
        live: LiveService,
        *,
        now: Callable[[], datetime],
        steps: StudySteps | None = None,
    ) -> None:
        self.store = store
        self.live = live
        self.steps = steps
        """The live service's policy that ends a study session at its steps (told each new one's)."""
        self._now = now
        self._lock = threading.Lock()  # one "next session" at a time: no two sessions per position

    # -- the researcher ------------------------------------------------------------------------

    def create(self, data: dict[str, Any], created_by: str | None) -> StudyRecord:
        """A study from the study file's values; :class:`StudyError` names what is wrong."""
        design = from_dict(data)  # every condition makes a session (``design.spec_of``)
        return self.store.studies.add_study(design.name, design.protocol, dict(data), created_by)

    def design(self, study_id: str) -> tuple[StudyRecord, StudyDesign]:
        study = self.store.studies.study(study_id)
        return study, from_dict(study.design)

    def enrol(self, study_id: str, username: str | None = None) -> Enrolment:
        """The next participant: an existing account, or (no ``username``) a one-time link."""
        _study, design = self.design(study_id)

        def assign(number: int) -> tuple[str, tuple[str, ...]]:
            return code_of(number), design.order_of(number)

        if username is not None:
            if self.store.accounts.user(username) is None:
                raise StudyError(f"no user named {username!r}: add the account first (`sparc users add`)")
            p = self.store.studies.add_participant(
                study_id, assign, limit=design.participants, username=username
            )
            return Enrolment(p, f"/studies/{study_id}/participate")
        secret = new_secret()
        link = NewLink(digest(secret), self._now() + LINK_TTL)
        p = self.store.studies.add_participant(study_id, assign, limit=design.participants, link=link)
        return Enrolment(p, f"/study/join?token={secret}")

    def new_link(self, study_id: str, code: str) -> str:
        """A new one-time link for a participant enrolled by link (who lost theirs): its path.

        The old link stops working (an account has one link at a time); where the participant was
        in the study is untouched, so the new link takes them back there."""
        p = self.store.studies.participant(study_id, code)
        if not p.by_link:
            raise StudyError(
                f"participant {code} takes part with their own account ({p.username!r}): "
                "they sign in with it, there is no link to re-issue"
            )
        if p.withdrawn_at is not None:
            raise StudyConflict(f"participant {code} was withdrawn: no new link")
        user = self.store.accounts.user(p.username)
        if user is None:
            raise StudyError(f"the account of participant {code} was removed: enrol a new participant")
        secret = new_secret()
        self.store.accounts.add_sign_in_link(user.id, digest(secret), self._now() + LINK_TTL)
        return f"/study/join?token={secret}"

    def withdraw(self, study_id: str, code: str) -> Participant:
        """Withdraw a participant: their data is kept and marked, and left out of the results; a
        session of theirs that runs is ended (its steps stay in the log)."""
        now = self.progress(study_id, code)
        p = self.store.studies.withdraw(study_id, code)
        if now.stage == "session" and now.session is not None:
            with contextlib.suppress(Conflict):  # it ended meanwhile
                self.live.end(now.session.session_id)
        return p

    def board(self, study_id: str) -> list[BoardRow]:
        """Every participant: where they are and when they were last seen."""
        self.store.studies.study(study_id)  # StudyNotFound first
        answers = self.store.studies.questionnaires(study_id)
        rows = []
        for p in self.store.studies.participants(study_id):
            now = self.progress(study_id, p.code)
            seen = [p.enrolled_at]
            for tie in self.store.studies.sessions(study_id, p.code):
                info = self.store.get_session(tie.session_id)
                seen.append(info.created_at)
                if info.ended_at is not None:
                    seen.append(info.ended_at)
                if info.pending is not None:
                    seen.append(info.pending.proposed_at)
                if tie.session_id in answers:
                    seen.append(answers[tie.session_id].submitted_at)
            rows.append(BoardRow(now, max(seen)))
        return rows

    # -- the participant -----------------------------------------------------------------------

    def progress(self, study_id: str, code: str) -> Progress:
        """Where the participant is, from the stored sessions and questionnaires."""
        _study, design = self.design(study_id)
        p = self.store.studies.participant(study_id, code)
        ties = self.store.studies.sessions(study_id, code)
        total = len(p.order)
        if p.withdrawn_at is not None:
            return Progress(p, "withdrawn", ties[-1].position if ties else 0, total)
        if ties:
            last = ties[-1]
            info = self.live.get(last.session_id)  # a due time-out first
            if info.status is not Status.ENDED:
                return Progress(p, "session", last.position, total, last)
            if last.position > 0 and last.session_id not in self.store.studies.questionnaires(study_id):
                return Progress(p, "questionnaire", last.position, total, last)
            position = last.position + 1
        else:
            position = 0 if design.practice_steps > 0 else 1
        if position > total:
            return Progress(p, "finished", total, total)
        return Progress(p, "start", position, total)

    def next_session(self, study_id: str, code: str) -> tuple[SessionInfo, StudySession, bool]:
        """The participant's session: the one that runs (resumed if paused), or the next one.

        ``(session, study session, created)``; :class:`StudyConflict` while a questionnaire is owed,
        :class:`StudyFinished` after the last condition.
        """
        with self._lock:
            now = self.progress(study_id, code)
            if now.stage == "session" and now.session is not None:
                info = self.live.get(now.session.session_id)
                if info.status is Status.PAUSED:
                    info = self.live.resume(info.id)
                return info, now.session, False
            if now.stage == "questionnaire":
                raise StudyConflict(
                    f"the questionnaire of session {now.position} ({now.condition}) is still owed: "
                    "answer it first (POST /api/sessions/{id}/questionnaire)"
                )
            if now.stage == "finished":
                raise StudyFinished(f"participant {code} has finished every condition of the study")
            if now.stage == "withdrawn":
                raise StudyConflict(f"participant {code} was withdrawn from the study")
            return (*self._start(study_id, now), True)

    def _start(self, study_id: str, now: Progress) -> tuple[SessionInfo, StudySession]:
        _study, design = self.design(study_id)
        p, name = now.participant, now.condition or PRACTICE
        template = design.condition(p.order[0] if now.position == 0 else name)
        steps = design.practice_steps if now.position == 0 else template.steps
        # The name says neither the condition nor the learner: the participant sees it (the blind).
        spec = spec_of(template, session_name(p.code, now.position, now.total))
        info = self.live.create(spec, owner=p.username)
        tie = StudySession(info.id, study_id, p.code, name, now.position, steps)
        try:
            self.store.studies.add_session(tie)
        except Exception:
            self.live.end(info.id)
            raise
        if self.steps is not None:
            self.steps.limit(info.id, steps)
        return info, tie

    def answer(
        self, session_id: str, scales: dict[str, int], set_at: dict[str, str] | None = None
    ) -> Questionnaire:
        """Keep the raw TLX of an ended study session (``set_at``: when each scale was set);
        :class:`StudyConflict` before it has ended."""
        tie = self.store.studies.session(session_id)
        if tie is None or tie.position == 0:
            what = "the practice" if tie is not None else "this session"
            raise NotAStudySession(f"{what} has no questionnaire: only a study's condition sessions do")
        if self.live.get(session_id).status is not Status.ENDED:
            raise StudyConflict("the session has not ended yet: the questionnaire comes after it")
        return self.store.studies.add_questionnaire(session_id, scales, set_at)

    def may_end(self, session_id: str) -> None:
        """:class:`StudyConflict` when a person would end a study session before its steps (it ends
        itself then; ending it early would move the participant on with a short session)."""
        tie = self.store.studies.session(session_id)
        if tie is None:
            return
        info = self.live.get(session_id)
        if info.status is not Status.ENDED and info.step_count < tie.steps:
            what = "the practice" if tie.position == 0 else "a study session"
            raise StudyConflict(
                f"{what} cannot be ended early: it ends itself after its {tie.steps} steps "
                f"({info.step_count} so far); pause it to take a break"
            )

    # -- the blind -----------------------------------------------------------------------------

    def blind(self, username: str, session_id: str | None = None) -> str | None:
        """Why the person may not see the expert's pages now (``None``: they may).

        While someone takes part in a study (not finished, not withdrawn) they see no expert,
        scorecard, replay, map, progress or new session; a study session of their own stays
        closed to them after it too, unless the study debriefs (``debrief``) and they finished.
        """
        participations = self.store.studies.participations(username)
        if not participations:
            return None  # never a participant: the one read (a study session is a participant's)
        for p in participations:
            if self.progress(p.study_id, p.code).stage not in ("finished", "withdrawn"):
                return "while you take part in a study this page is closed to you"
        tie = None if session_id is None else self.store.studies.session(session_id)
        if tie is None:
            return None
        p = self.store.studies.participant(tie.study_id, tie.code)
        if p.username != username:
            return None  # a researcher reading it
        _study, design = self.design(tie.study_id)
        if design.debrief and self.progress(tie.study_id, tie.code).stage == "finished":
            return None
        return "a study session's review stays closed to its participant"

    def blind_to(self, username: str, session_ids: Iterable[str]) -> set[str]:
        """Which of these sessions the person reads under the blind (:meth:`blind`)."""
        if not self.store.studies.participations(username):
            return set()  # never a participant: the one read
        return {s for s in session_ids if self.blind(username, s) is not None}

    def participant_of(self, username: str) -> Participant | None:
        """The newest participation of a person (the participant's page finds their study so)."""
        found = self.store.studies.participations(username)
        return found[-1] if found else None
