"""The studies API: create a study, enrol participants, hand out sessions, take questionnaires,
read the results (``docs/api.md``, "Studies"; ``docs/studies.md``).

Researchers (the ``read_all`` permission) create studies, enrol and read results; a participant
asks for their own next session and answers the questionnaire of their own sessions (the session
routes' ownership check applies: the participant's account owns its study sessions).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from typing import Annotated, Literal

from fastapi import HTTPException, Query, Request, Response, status

from app.domain import Permission
from app.sessions.codebook import MEDIA_TYPES
from app.store import SessionInfo
from app.store.studies import Participant, StudyNotFound, StudySession
from app.studies.analysis import raw_tlx
from app.studies.design import StudyError
from app.studies.results import datapackage, results_bytes, study_results
from app.studies.service import BoardRow, NotAStudySession, Progress, StudyFinished, StudyService
from app.web.api.routing import SUPERVISE, json_response, resource_router
from app.web.auth import Principal, UserDep, allow
from app.web.blind import BlindDep
from app.web.deps import StudiesDep
from app.web.study_schemas import (
    EnrolIn,
    EnrolmentOut,
    LinkOut,
    ParticipantOut,
    ParticipantProgressOut,
    QuestionnaireIn,
    QuestionnaireOut,
    StudyCreate,
    StudyListed,
    StudyOut,
    StudySessionOut,
)

router = resource_router("studies", {410: {"description": "the participant has finished every condition"}})
RESEARCH = [allow(Permission.READ_ALL)]


@contextmanager
def study_errors() -> Iterator[None]:
    """The studies' errors as HTTP: 404 unknown, 410 finished, 422 a bad study (conflicts: 409)."""
    try:
        yield
    except (StudyNotFound, NotAStudySession) as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None
    except StudyFinished as exc:
        raise HTTPException(status.HTTP_410_GONE, str(exc)) from None
    except StudyError as exc:
        raise HTTPException(422, str(exc)) from None


def study_out(studies: StudyService, study_id: str) -> StudyOut:
    study, design = studies.design(study_id)
    return StudyOut(
        id=study.id,
        name=study.name,
        protocol=study.protocol,
        participants=design.participants,
        practice_steps=design.practice_steps,
        conditions=list(study.design["conditions"]),
        orders=[list(o) for o in design.orders()],
        created_by=study.created_by,
        created_at=study.created_at,
    )


class _Tied:
    """A session read with its place in the study (``StudySessionOut`` reads attributes)."""

    def __init__(self, info: SessionInfo, tie: StudySession) -> None:
        self._info = info
        self.study_id, self.participant, self.study_condition = tie.study_id, tie.code, tie.condition
        self.position, self.steps_total = tie.position, tie.steps

    def __getattr__(self, name: str) -> object:
        return getattr(self._info, name)


def session_out(info: SessionInfo, tie: StudySession) -> StudySessionOut:
    return StudySessionOut.model_validate(_Tied(info, tie))


def progress_out(now: Progress) -> ParticipantProgressOut:
    return ParticipantProgressOut(
        participant=now.participant.code,
        stage=now.stage,
        position=now.position,
        total=now.total,
        condition=now.condition,
        session_id=None if now.session is None else now.session.session_id,
    )


def _own(user: Principal, participant: Participant) -> None:
    if participant.username != user.user.username and not user.may(Permission.READ_ALL):
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"the study has no participant {participant.code!r}")


@router.post("/studies", status_code=201, response_model=StudyOut, dependencies=RESEARCH)
def create_study(body: StudyCreate, user: UserDep, studies: StudiesDep) -> Response:
    """Create a study from the study file's values (``docs/studies.md``)."""
    with study_errors():
        study = studies.create(body.values(), user.user.username)
        return json_response(study_out(studies, study.id), status.HTTP_201_CREATED)


@router.get("/studies", response_model=list[StudyListed], dependencies=RESEARCH)
def list_studies(studies: StudiesDep) -> Response:
    """Every study, oldest first, with how many participants it has enrolled."""
    out = []
    for study in studies.store.studies.studies():
        _study, design = studies.design(study.id)
        enrolled = len(studies.store.studies.participants(study.id))
        names = [c.name for c in design.conditions]
        out.append(
            StudyListed(
                id=study.id,
                name=study.name,
                conditions=names,
                enrolled=enrolled,
                participants=design.participants,
                created_by=study.created_by,
                created_at=study.created_at,
            ).model_dump(mode="json")
        )
    return Response(json.dumps(out), media_type="application/json")


@router.get("/studies/{study_id}", response_model=StudyOut, dependencies=RESEARCH)
def get_study(study_id: str, studies: StudiesDep) -> Response:
    """A study: its design and the Latin square's orders."""
    with study_errors():
        return json_response(study_out(studies, study_id))


@router.post(
    "/studies/{study_id}/participants", status_code=201, response_model=EnrolmentOut, dependencies=RESEARCH
)
def enrol_participant(study_id: str, body: EnrolIn, request: Request, studies: StudiesDep) -> Response:
    """Enrol the next participant (P01, P02, …) with the next order of the Latin square."""
    with study_errors():
        done = studies.enrol(study_id, body.username)
    p = done.participant
    link = str(request.base_url).rstrip("/") + done.link
    out = EnrolmentOut(code=p.code, link=link, order=list(p.order), username=p.username)
    return json_response(out, status.HTTP_201_CREATED)


def participant_out(row: BoardRow) -> ParticipantOut:
    p = row.progress.participant
    return ParticipantOut(
        **progress_out(row.progress).model_dump(),
        username=p.username,
        by_link=p.by_link,
        last_seen=row.last_seen,
        withdrawn_at=p.withdrawn_at,
    )


@router.get("/studies/{study_id}/participants", response_model=list[ParticipantOut], dependencies=RESEARCH)
def list_participants(study_id: str, studies: StudiesDep) -> Response:
    """The board: every participant, where they are and when they were last seen."""
    with study_errors():
        rows = studies.board(study_id)
    body = [participant_out(r).model_dump(mode="json") for r in rows]
    return Response(json.dumps(body), media_type="application/json")


@router.post(
    "/studies/{study_id}/participants/{code}/link",
    status_code=201,
    response_model=LinkOut,
    dependencies=RESEARCH,
)
def reissue_link(study_id: str, code: str, request: Request, studies: StudiesDep) -> Response:
    """A new one-time link for a participant who lost theirs; the old one stops working (422 for a
    participant with their own account, 409 for a withdrawn one)."""
    with study_errors():
        path = studies.new_link(study_id, code)
    link = str(request.base_url).rstrip("/") + path
    return json_response(LinkOut(participant=code, link=link), status.HTTP_201_CREATED)


@router.post(
    "/studies/{study_id}/participants/{code}/withdraw", response_model=ParticipantOut, dependencies=RESEARCH
)
def withdraw_participant(study_id: str, code: str, studies: StudiesDep) -> Response:
    """Withdraw a participant: their data is kept and marked, and left out of the results (409 twice)."""
    with study_errors():
        studies.withdraw(study_id, code)
        row = next(r for r in studies.board(study_id) if r.progress.participant.code == code)
    return json_response(participant_out(row))


@router.get(
    "/studies/{study_id}/participants/{code}", response_model=ParticipantProgressOut, dependencies=SUPERVISE
)
def get_participant_progress(
    study_id: str, code: str, user: UserDep, studies: StudiesDep, blind: BlindDep
) -> Response:
    """Where the participant is: start, session, questionnaire or finished (the condition's name
    is null for the participant while the study keeps its blind)."""
    with study_errors():
        now = studies.progress(study_id, code)
    _own(user, now.participant)
    out = progress_out(now)
    return json_response(out.model_copy(update={"condition": None}) if blind else out)


@router.post(
    "/studies/{study_id}/participants/{code}/next",
    status_code=201,
    response_model=StudySessionOut,
    responses={200: {"model": StudySessionOut, "description": "the session that runs, again"}},
    dependencies=SUPERVISE,
)
def start_next_session(study_id: str, code: str, user: UserDep, studies: StudiesDep) -> Response:
    """The participant's next session (201); the running one again (200); 409 while a
    questionnaire is owed; 410 when every condition is done. The participant reads it under the
    blind (no learner, condition or child); a researcher starting it for them reads it all."""
    with study_errors():
        _own(user, studies.store.studies.participant(study_id, code))
        info, tie, created = studies.next_session(study_id, code)
    out = session_out(info, tie)
    if studies.blind(user.user.username, info.id) is not None:
        out = out.blinded()
    return json_response(out, 201 if created else 200)


@router.post(
    "/sessions/{session_id}/questionnaire",
    status_code=201,
    response_model=QuestionnaireOut,
    dependencies=SUPERVISE,
)
def answer_questionnaire(session_id: str, body: QuestionnaireIn, studies: StudiesDep) -> Response:
    """The raw NASA-TLX of an ended study session (409 before it has ended, or twice)."""
    sent = datetime.now(UTC).isoformat()  # a script sets every scale as it sends them
    with study_errors():
        answer = studies.answer(session_id, body.scales(), dict.fromkeys(body.scales(), sent))
    out = QuestionnaireOut(
        session_id=answer.session_id,
        scales=answer.scales,
        tlx=raw_tlx({k: float(v) for k, v in answer.scales.items()}),
        submitted_at=answer.submitted_at,
        set_at=answer.set_at,  # type: ignore[arg-type]  # ISO times: pydantic reads them
    )
    return json_response(out, status.HTTP_201_CREATED)


ResultFormat = Literal["json", "csv", "parquet"]


_RESULT_TYPES: dict[str, object] = {
    "application/json": {},
    "text/csv": {},
    "application/vnd.apache.parquet": {},
}


@router.get("/studies/{study_id}/results", dependencies=RESEARCH, responses={200: {"content": _RESULT_TYPES}})
def get_study_results(
    study_id: str,
    studies: StudiesDep,
    format: Annotated[ResultFormat, Query(description="json, csv or parquet")] = "json",
) -> Response:
    """One row per participant × condition; ``json`` adds the summary and the paired comparisons."""
    with study_errors():
        found = study_results(studies.store, study_id)
    if format == "json":
        return Response(json.dumps(found.as_json()), media_type="application/json")
    name = f"study-{study_id[:8]}-results.{format}"
    headers = {"Content-Disposition": f'attachment; filename="{name}"'}
    return Response(results_bytes(found, format), media_type=MEDIA_TYPES[format], headers=headers)


@router.get("/studies/{study_id}/datapackage.json", dependencies=RESEARCH)
def get_results_codebook(
    study_id: str,
    studies: StudiesDep,
    format: Annotated[Literal["csv", "parquet"], Query(description="the results file it describes")] = "csv",
) -> Response:
    """The Frictionless Data Package (the codebook) of the results export."""
    with study_errors():
        found = study_results(studies.store, study_id)
    body = datapackage(found, f"study-{study_id[:8]}-results.{format}", format)
    return Response(json.dumps(body, indent=2), media_type="application/json")
