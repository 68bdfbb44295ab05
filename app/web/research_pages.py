"""The researcher's study pages: the studies, a new study, a study's board (``docs/studies.md``).

``/studies`` lists the studies; ``/studies/new`` creates one from a form or an uploaded study
file, through the same check as ``sparc study create`` and ``POST /api/studies``
(``StudyService.create``: a sentence naming the first problem); ``/studies/{id}`` shows its
conditions, the Latin square's orders and the board of participants (stage, position, last seen;
``/studies/{id}/board`` redraws it every few seconds), and enrols, re-issues a lost link (the link
to hand over, also as a QR code made on the server) and withdraws. Every route needs the
``read_all`` permission (researchers and admins); the results page is :mod:`app.web.study_pages`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from typing import Annotated, Any, ClassVar

import segno
from fastapi import APIRouter, Depends, Form, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from starlette.datastructures import UploadFile as StarletteUpload

from app.domain import PAPER_CHILDREN, Permission
from app.store.studies import StudyConflict, StudyNotFound, StudyRecord
from app.studies.design import MAX_CONDITIONS, STUDY_LEARNERS, StudyDesign, StudyError, read_toml
from app.studies.service import BoardRow, StudyService
from app.web.auth import UserDep, allow, page_user
from app.web.deps import StudiesDep, TemplatesDep
from app.web.views import View, show

router = APIRouter(include_in_schema=False, dependencies=[Depends(page_user), allow(Permission.READ_ALL)])
#: The new-study form's condition rows (a row without a name is left out).
FORM_CONDITIONS = 4
#: The largest study file an upload may be.
MAX_STUDY_FILE = 64 * 1024
STAGE_WORDS = {
    "start": "to start",
    "session": "in a session",
    "questionnaire": "questionnaire owed",
    "finished": "finished",
    "withdrawn": "withdrawn",
}


@dataclass(frozen=True, slots=True)
class StudyLine:
    """A study in the list."""

    id: str
    name: str
    conditions: str
    enrolled: int
    planned: int
    created_by: str
    created_at: datetime


@dataclass(frozen=True, slots=True)
class StudiesPage(View):
    """Every study, with a way to create one."""

    template: ClassVar[str] = "studies.html"
    studies: tuple[StudyLine, ...]


@dataclass(frozen=True, slots=True)
class NewStudyPage(View):
    """The new-study form and the study-file upload; ``problem`` says why the last was refused."""

    template: ClassVar[str] = "study_new.html"
    form: dict[str, str] = field(default_factory=dict)
    problem: str = ""
    rows: int = FORM_CONDITIONS
    learners: tuple[str, ...] = STUDY_LEARNERS
    children: tuple[str, ...] = tuple(p.value for p in PAPER_CHILDREN)


@dataclass(frozen=True, slots=True)
class BoardLine:
    """A participant on the board, in words."""

    code: str
    account: str
    """Their own account's name, or "one-time link"."""
    by_link: bool
    stage: str
    stage_words: str
    where: str
    """"session 2 of 3 (wizard)", "practice", "3 of 3 done", …"""
    last_seen: datetime
    withdrawn: bool


@dataclass(frozen=True, slots=True)
class Board(View):
    """The board of participants (a part of the study's page, redrawn on its own)."""

    template: ClassVar[str] = "_study_board.html"
    study_id: str
    lines: tuple[BoardLine, ...]


@dataclass(frozen=True, slots=True)
class StudyPage(View):
    """A study: its conditions, the orders, the board; and the link just made, when there is one."""

    template: ClassVar[str] = "study.html"
    study: StudyRecord
    design: StudyDesign
    orders: tuple[tuple[int, str], ...]
    """(participant k's row number from 1, the order in words)."""
    board: Board
    enrolled: int
    link: str = ""
    """A link just made (enrolled, or re-issued): shown once, to hand over."""
    link_for: str = ""
    qr: str = ""
    """The link as a QR code: an inline SVG, made here (the template prints it as it is)."""
    problem: str = ""


def board_line(row: BoardRow) -> BoardLine:
    """A participant on the board, in words."""
    now, p = row.progress, row.progress.participant
    if now.stage == "finished":
        where = f"{now.total} of {now.total} done"
    elif now.stage == "withdrawn":
        where = f"withdrawn after {now.position} of {now.total}"
    elif now.position == 0:
        where = "practice"
    else:
        where = f"session {now.position} of {now.total} ({now.condition})"
    account = "one-time link" if p.by_link else p.username
    words = STAGE_WORDS[now.stage]
    return BoardLine(
        p.code, account, p.by_link, now.stage, words, where, row.last_seen, now.stage == "withdrawn"
    )


QR_WORDS = "The participant's link as a QR code"


def qr_code(link: str) -> str:
    """The link as a QR code: an inline SVG made here (segno), nothing fetched."""
    svg = segno.make(link, error="m").svg_inline(scale=4, title=QR_WORDS)
    return str(svg).replace("<svg ", f'<svg role="img" aria-label="{QR_WORDS}" ', 1)


def study_page(
    studies: StudyService, study_id: str, *, link: str = "", link_for: str = "", problem: str = ""
) -> StudyPage:
    study, design = studies.design(study_id)
    orders = tuple((k + 1, " → ".join(o)) for k, o in enumerate(design.orders()))
    rows = studies.board(study_id)
    board = Board(study_id, tuple(board_line(r) for r in rows))
    qr = qr_code(link) if link else ""
    return StudyPage(study, design, orders, board, len(rows), link, link_for, qr, problem)


def _see(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=status.HTTP_303_SEE_OTHER)


@router.get("/studies", response_class=HTMLResponse)
def studies_page(request: Request, studies: StudiesDep, templates: TemplatesDep) -> Response:
    """Every study: its conditions, how many are enrolled, who made it."""
    lines = []
    for study in studies.store.studies.studies():
        _study, design = studies.design(study.id)
        names = ", ".join(c.name for c in design.conditions)
        enrolled = len(studies.store.studies.participants(study.id))
        who = study.created_by or "—"
        lines.append(
            StudyLine(study.id, study.name, names, enrolled, design.participants, who, study.created_at)
        )
    return show(request, templates, StudiesPage(tuple(reversed(lines))))


@router.get("/studies/new", response_class=HTMLResponse)
def new_study_page(request: Request, templates: TemplatesDep) -> Response:
    """The new-study form and the study-file upload."""
    return show(request, templates, NewStudyPage())


def _number(text: str) -> Any:
    """A form's number as a number, or the text itself (the study's check then says what is wrong)."""
    text = text.strip()
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            continue
    return text


def study_values(form: dict[str, str]) -> dict[str, Any]:
    """The study file's values a new-study form stands for (the study's own check follows)."""
    data: dict[str, Any] = {"name": form.get("name", ""), "protocol": form.get("protocol", "")}
    for key in ("participants", "practice_steps"):
        if form.get(key, "").strip():
            data[key] = _number(form[key])
    data["debrief"] = form.get("debrief") == "on"
    conditions = []
    for i in range(MAX_CONDITIONS):
        name = form.get(f"c{i}_name", "").strip()
        if not name:
            continue
        condition: dict[str, Any] = {"name": name}
        for key in ("learner", "child"):
            if form.get(f"c{i}_{key}"):
                condition[key] = form[f"c{i}_{key}"]
        condition["steps"] = _number(form.get(f"c{i}_steps", ""))
        countdown = form.get(f"c{i}_countdown_s", "").strip()
        if countdown and condition.get("learner") != "wizard":
            condition["countdown_s"] = None if countdown.lower() == "none" else _number(countdown)
        conditions.append(condition)
    data["conditions"] = conditions
    return data


@router.post("/studies/new", response_class=HTMLResponse)
async def create_study_from_form(
    request: Request, user: UserDep, studies: StudiesDep, templates: TemplatesDep
) -> Response:
    """Create a study from the form (or from the uploaded study file, when one is sent)."""
    raw = await request.form()
    form = {k: v for k, v in raw.items() if isinstance(v, str)}
    upload = raw.get("study_file")
    try:
        if isinstance(upload, StarletteUpload) and upload.filename:
            data = read_toml(await _read_upload(upload), upload.filename)
        else:
            data = study_values(form)
        study = await run_in_threadpool(studies.create, data, user.user.username)
    except StudyError as exc:
        page = NewStudyPage(form, f"Not created: {exc}.")
        return show(request, templates, page, status_code=422)
    finally:
        await raw.close()  # the upload's spooled file
    return _see(f"/studies/{study.id}")


async def _read_upload(upload: StarletteUpload) -> bytes:
    raw = await upload.read(MAX_STUDY_FILE + 1)
    if len(raw) > MAX_STUDY_FILE:
        raise StudyError(f"a study file is at most {MAX_STUDY_FILE // 1024} KiB")
    return raw


def _not_found(request: Request, templates: TemplatesDep, exc: StudyNotFound) -> Response:
    ctx = {"title": "Not found", "detail": str(exc), "back": None}
    return templates.TemplateResponse(request, "message.html", ctx, status_code=404)


@router.get("/studies/{study_id}", response_class=HTMLResponse)
def study_view(request: Request, study_id: str, studies: StudiesDep, templates: TemplatesDep) -> Response:
    """A study: its conditions, the orders, the board of participants."""
    try:
        return show(request, templates, study_page(studies, study_id))
    except StudyNotFound as exc:
        return _not_found(request, templates, exc)


@router.get("/studies/{study_id}/board", response_class=HTMLResponse)
def board_part(request: Request, study_id: str, studies: StudiesDep, templates: TemplatesDep) -> Response:
    """The board alone (the study's page redraws it every few seconds)."""
    try:
        rows = studies.board(study_id)
    except StudyNotFound as exc:
        return _not_found(request, templates, exc)
    return show(request, templates, Board(study_id, tuple(board_line(r) for r in rows)))


def _link_page(
    request: Request, templates: TemplatesDep, studies: StudyService, study_id: str, path: str, code: str
) -> Response:
    link = str(request.base_url).rstrip("/") + path
    page = study_page(studies, study_id, link=link, link_for=code)
    return show(request, templates, page, status_code=201)


def _refused(
    request: Request, templates: TemplatesDep, studies: StudyService, study_id: str, exc: Exception
) -> Response:
    page = study_page(studies, study_id, problem=f"Not done: {exc}.")
    return show(request, templates, page, status_code=409 if isinstance(exc, StudyConflict) else 422)


@router.post("/studies/{study_id}/enrol", response_class=HTMLResponse)
def enrol_from_page(
    request: Request,
    study_id: str,
    studies: StudiesDep,
    templates: TemplatesDep,
    username: Annotated[str, Form(max_length=64)] = "",
) -> Response:
    """Enrol the next participant (a one-time link, or an existing account): the link to hand over."""
    try:
        done = studies.enrol(study_id, username.strip() or None)
    except StudyNotFound as exc:
        return _not_found(request, templates, exc)
    except (StudyError, StudyConflict) as exc:
        return _refused(request, templates, studies, study_id, exc)
    return _link_page(request, templates, studies, study_id, done.link, done.participant.code)


@router.post("/studies/{study_id}/participants/{code}/link", response_class=HTMLResponse)
def reissue_from_page(
    request: Request, study_id: str, code: str, studies: StudiesDep, templates: TemplatesDep
) -> Response:
    """A new one-time link for a participant who lost theirs (the old one stops working)."""
    try:
        path = studies.new_link(study_id, code)
    except StudyNotFound as exc:
        return _not_found(request, templates, exc)
    except (StudyError, StudyConflict) as exc:
        return _refused(request, templates, studies, study_id, exc)
    return _link_page(request, templates, studies, study_id, path, code)


@router.post("/studies/{study_id}/participants/{code}/withdraw", response_class=HTMLResponse)
def withdraw_from_page(
    request: Request, study_id: str, code: str, studies: StudiesDep, templates: TemplatesDep
) -> Response:
    """Withdraw a participant (their data kept and marked, left out of the results)."""
    try:
        studies.withdraw(study_id, code)
    except StudyNotFound as exc:
        return _not_found(request, templates, exc)
    except StudyConflict as exc:
        return _refused(request, templates, studies, study_id, exc)
    return _see(f"/studies/{study_id}")
