"""Studies in the database: studies, participants, study sessions and questionnaires. SQL only.

A study keeps its design as plain values (what ``app.studies.design`` reads); a participant their
code, account and order of conditions; a study session ties a session to (study, participant,
condition, position); a questionnaire the raw TLX's six subscales. Every write goes through the
store's one writer thread; reads run on the caller's thread. ``docs/studies.md`` has the path.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any, cast

from sqlalchemy import Table, func, insert, select, update
from sqlalchemy.engine import Connection, RowMapping
from sqlalchemy.exc import IntegrityError

from app.domain import TLX_SCALES, Role
from app.store.accounts import LINKS, USERS
from app.store.database import Database, new_id, translate_errors, utcnow
from app.store.errors import StoreError
from app.store.models import ParticipantModel, QuestionnaireModel, StudyModel, StudySessionModel
from app.store.writer import Writer

STUDIES = cast(Table, StudyModel.__table__)
PARTICIPANTS = cast(Table, ParticipantModel.__table__)
STUDY_SESSIONS = cast(Table, StudySessionModel.__table__)
QUESTIONNAIRES = cast(Table, QuestionnaireModel.__table__)


class StudyNotFound(StoreError, KeyError):
    """No study (or no participant of it) by that id or code."""

    def __str__(self) -> str:
        return str(self.args[0])


class StudyConflict(StoreError):
    """The write does not fit what is stored (study full, position taken, questionnaire given)."""


@dataclass(frozen=True, slots=True)
class StudyRecord:
    id: str
    name: str
    protocol: str
    design: dict[str, Any]
    """The study file's values (``app.studies.design.from_dict`` reads them)."""
    created_by: str | None
    created_at: datetime


@dataclass(frozen=True, slots=True)
class Participant:
    study_id: str
    code: str
    number: int
    """From 0 (P01): the row of the Latin square the participant took."""
    username: str
    by_link: bool
    order: tuple[str, ...]
    enrolled_at: datetime
    withdrawn_at: datetime | None = None
    """When the researcher withdrew them (``None``: they take part)."""


@dataclass(frozen=True, slots=True)
class StudySession:
    session_id: str
    study_id: str
    code: str
    condition: str
    position: int
    """0: the practice; 1, 2, …: the participant's conditions in their order."""
    steps: int


@dataclass(frozen=True, slots=True)
class Questionnaire:
    session_id: str
    scales: dict[str, int]
    submitted_at: datetime
    set_at: dict[str, str] | None = None
    """When the participant set each scale (scale → ISO time); ``None`` for answers stored without."""


def _study(r: RowMapping) -> StudyRecord:
    return StudyRecord(r["id"], r["name"], r["protocol"], dict(r["design"]), r["created_by"], r["created_at"])


def _participant(r: RowMapping) -> Participant:
    return Participant(
        r["study_id"],
        r["code"],
        r["number"],
        r["username"],
        bool(r["by_link"]),
        tuple(r["condition_order"]),
        r["enrolled_at"],
        r.get("withdrawn_at"),
    )


def _session(r: RowMapping) -> StudySession:
    return StudySession(r["session_id"], r["study_id"], r["code"], r["condition"], r["position"], r["steps"])


def _questionnaire(r: RowMapping) -> Questionnaire:
    scales = {s: int(r[s]) for s in TLX_SCALES}
    return Questionnaire(r["session_id"], scales, r["submitted_at"], r.get("set_at"))


@dataclass(frozen=True, slots=True)
class NewLink:
    """A one-time link for a participant without an account: its hash and until when it works."""

    token_hash: str
    expires_at: datetime


def _link_account(conn: Connection, username: str, link: NewLink) -> None:
    """A trainee account without a password for a participant, signed in by the one-time link."""
    user_id, now = new_id(), utcnow()
    values = {"id": user_id, "username": username, "role": Role.TRAINEE.value, "password_hash": None}
    conn.execute(insert(USERS).values(created_at=now, **values))
    link_values = {"token_hash": link.token_hash, "expires_at": link.expires_at}
    conn.execute(insert(LINKS).values(user_id=user_id, created_at=now, **link_values))


class Studies:
    """The studies of one database."""

    def __init__(self, db: Database, writer: Writer) -> None:
        self.db = db
        self._writer = writer

    def _rows(self, query: Any, what: str) -> list[RowMapping]:
        with translate_errors(what), self.db.engine.connect() as conn:
            return list(conn.execute(query).mappings())

    # -- reads ---------------------------------------------------------------------------------

    def study(self, study_id: str) -> StudyRecord:
        """The study; :class:`StudyNotFound` if there is none."""
        rows = self._rows(select(STUDIES).where(STUDIES.c.id == study_id), "reading a study")
        if not rows:
            raise StudyNotFound(f"no study with id {study_id!r}")
        return _study(rows[0])

    def studies(self) -> list[StudyRecord]:
        """Every study, oldest first."""
        query = select(STUDIES).order_by(STUDIES.c.created_at, STUDIES.c.id)
        return [_study(r) for r in self._rows(query, "listing studies")]

    def participants(self, study_id: str) -> list[Participant]:
        """The study's participants, P01 first."""
        query = (
            select(PARTICIPANTS).where(PARTICIPANTS.c.study_id == study_id).order_by(PARTICIPANTS.c.number)
        )
        return [_participant(r) for r in self._rows(query, "listing participants")]

    def participant(self, study_id: str, code: str) -> Participant:
        """The participant of that code; :class:`StudyNotFound` if there is none."""
        query = select(PARTICIPANTS).where(PARTICIPANTS.c.study_id == study_id, PARTICIPANTS.c.code == code)
        rows = self._rows(query, "reading a participant")
        if not rows:
            raise StudyNotFound(f"the study has no participant {code!r}")
        return _participant(rows[0])

    def participations(self, username: str) -> list[Participant]:
        """Every study the person takes part in (oldest enrolment first)."""
        query = (
            select(PARTICIPANTS)
            .where(PARTICIPANTS.c.username == username)
            .order_by(PARTICIPANTS.c.enrolled_at)
        )
        return [_participant(r) for r in self._rows(query, "reading participations")]

    def sessions(self, study_id: str, code: str | None = None) -> list[StudySession]:
        """The study's sessions (of one participant), by participant and position."""
        query = select(STUDY_SESSIONS).where(STUDY_SESSIONS.c.study_id == study_id)
        if code is not None:
            query = query.where(STUDY_SESSIONS.c.code == code)
        query = query.order_by(STUDY_SESSIONS.c.code, STUDY_SESSIONS.c.position)
        return [_session(r) for r in self._rows(query, "listing study sessions")]

    def session(self, session_id: str) -> StudySession | None:
        """The study session a session is, if it is one."""
        query = select(STUDY_SESSIONS).where(STUDY_SESSIONS.c.session_id == session_id)
        rows = self._rows(query, "reading a study session")
        return _session(rows[0]) if rows else None

    def questionnaires(self, study_id: str) -> dict[str, Questionnaire]:
        """The study's questionnaires by session id."""
        query = (
            select(QUESTIONNAIRES)
            .join(STUDY_SESSIONS, STUDY_SESSIONS.c.session_id == QUESTIONNAIRES.c.session_id)
            .where(STUDY_SESSIONS.c.study_id == study_id)
        )
        return {r["session_id"]: _questionnaire(r) for r in self._rows(query, "reading questionnaires")}

    # -- writes --------------------------------------------------------------------------------

    def add_study(
        self, name: str, protocol: str, design: dict[str, Any], created_by: str | None
    ) -> StudyRecord:
        """A new study."""
        values = {
            "id": new_id(),
            "name": name,
            "protocol": protocol,
            "design": design,
            "created_by": created_by,
            "created_at": utcnow(),
        }

        def write(conn: Connection) -> StudyRecord:
            conn.execute(insert(STUDIES).values(**values))
            return _study(cast(RowMapping, values))

        return self._writer.run(write, "creating a study")

    def add_participant(
        self,
        study_id: str,
        assign: Callable[[int], tuple[str, Sequence[str]]],
        *,
        limit: int,
        username: str | None = None,
        link: NewLink | None = None,
    ) -> Participant:
        """Enrol the next participant: ``assign(number)`` gives their code and order of conditions.

        With ``username`` an existing account takes part; with ``link`` an account is made for the
        participant (a trainee, no password) with the one-time link's hash. At most ``limit``.
        """
        if (username is None) == (link is None):
            raise ValueError("a participant is either an account (username) or a one-time link")

        def write(conn: Connection) -> Participant:
            count = select(func.count()).select_from(PARTICIPANTS).where(PARTICIPANTS.c.study_id == study_id)
            number = int(conn.execute(count).scalar_one())
            if number >= limit:
                raise StudyConflict(f"the study is full: its {limit} participants are enrolled")
            code, order = assign(number)
            who = username or f"{code.lower()}.{study_id[:12]}"
            if link is not None:
                _link_account(conn, who, link)
            values = {
                "study_id": study_id,
                "code": code,
                "number": number,
                "username": who,
                "by_link": link is not None,
                "condition_order": list(order),
                "enrolled_at": utcnow(),
            }
            try:
                with conn.begin_nested():
                    conn.execute(insert(PARTICIPANTS).values(**values))
            except IntegrityError:
                raise StudyConflict(f"{who!r} already takes part in this study") from None
            return _participant(cast(RowMapping, values))

        self.study(study_id)  # StudyNotFound first
        return self._writer.run(write, "enrolling a participant")

    def add_session(self, link: StudySession) -> StudySession:
        """Tie a session to its study, participant, condition and position."""
        values = {
            "session_id": link.session_id,
            "study_id": link.study_id,
            "code": link.code,
            "condition": link.condition,
            "position": link.position,
            "steps": link.steps,
        }

        def write(conn: Connection) -> StudySession:
            try:
                with conn.begin_nested():
                    conn.execute(insert(STUDY_SESSIONS).values(**values))
            except IntegrityError:
                raise StudyConflict(
                    f"participant {link.code} already has a session at position {link.position}"
                ) from None
            return link

        return self._writer.run(write, "storing a study session")

    def add_questionnaire(
        self, session_id: str, scales: dict[str, int], set_at: dict[str, str] | None = None
    ) -> Questionnaire:
        """Keep a session's questionnaire; :class:`StudyConflict` if it was answered already."""
        answer = Questionnaire(session_id, {s: int(scales[s]) for s in TLX_SCALES}, utcnow(), set_at)

        def write(conn: Connection) -> Questionnaire:
            given = select(QUESTIONNAIRES.c.session_id).where(QUESTIONNAIRES.c.session_id == session_id)
            if conn.execute(given).first() is not None:
                raise StudyConflict("the questionnaire of this session was answered already")
            conn.execute(
                insert(QUESTIONNAIRES).values(
                    session_id=session_id, submitted_at=answer.submitted_at, set_at=set_at, **answer.scales
                )
            )
            return answer

        return self._writer.run(write, "storing a questionnaire")

    def withdraw(self, study_id: str, code: str) -> Participant:
        """Mark the participant withdrawn (now); their sessions and answers stay as they are."""
        self.participant(study_id, code)  # StudyNotFound first
        where = (PARTICIPANTS.c.study_id == study_id, PARTICIPANTS.c.code == code)

        def write(conn: Connection) -> None:
            done = conn.execute(
                update(PARTICIPANTS)
                .where(*where, PARTICIPANTS.c.withdrawn_at.is_(None))
                .values(withdrawn_at=utcnow())
            )
            if done.rowcount == 0:
                raise StudyConflict(f"participant {code} was withdrawn already")

        self._writer.run(write, "withdrawing a participant")
        return self.participant(study_id, code)
