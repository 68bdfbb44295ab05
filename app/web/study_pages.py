"""The studies' pages: the participant's path and the researcher's results (``docs/studies.md``).

``/study/join?token=…`` signs a participant in with their one-time link and sends them to
``/studies/{id}/participate``, which shows where they are: the instructions and the next session,
the NASA-TLX form when one is owed, or the thank-you page. A running session is the ordinary live
page; when it ends, its card's *Continue* (``/sessions/{id}/next``) comes back here.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any, ClassVar
from urllib.parse import quote

from fastapi import APIRouter, Depends, HTTPException, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from pydantic import ValidationError

from app.domain import TLX_MAX, TLX_MIN, TLX_SCALES, Permission, Status
from app.store.studies import StudyConflict, StudyRecord
from app.studies.analysis import MEASURES
from app.studies.figure import study_figure
from app.studies.results import study_results
from app.studies.service import StudyService
from app.web.api.studies import study_errors
from app.web.auth import UserDep, allow, page_user
from app.web.deps import AccountsDep, SettingsDep, StudiesDep, TemplatesDep
from app.web.login import form_fields, signed_in
from app.web.study_schemas import QuestionnaireIn
from app.web.views import View, show

router = APIRouter(include_in_schema=False, dependencies=[Depends(page_user), allow(Permission.SUPERVISE)])
research = APIRouter(include_in_schema=False, dependencies=[Depends(page_user), allow(Permission.READ_ALL)])
join = APIRouter(include_in_schema=False)

#: How the form asks each of the raw NASA-TLX's scales (Hart & Staveland 1988): label and question.
QUESTIONS = {
    "mental": ("Mental demand", "How mentally demanding was the task?"),
    "physical": ("Physical demand", "How physically demanding was the task?"),
    "temporal": ("Temporal demand", "How hurried or rushed was the pace of the task?"),
    "performance": (
        "Performance",
        f"How successful were you in doing what you were asked? ({TLX_MIN} perfect, {TLX_MAX} failure)",
    ),
    "effort": ("Effort", "How hard did you have to work to reach your level of performance?"),
    "frustration": ("Frustration", "How insecure, discouraged, irritated, stressed or annoyed were you?"),
}
#: The form's scales in the vocabulary's order: (name, label, question).
SCALES = tuple((name, *QUESTIONS[name]) for name in TLX_SCALES)


@dataclass(frozen=True, slots=True)
class ParticipantPage(View):
    """Where a participant is: the instructions and the next session, the NASA-TLX, or thanks."""

    template: ClassVar[str] = "study_participate.html"
    study: StudyRecord
    code: str
    """The participant's code (P01, …)."""
    stage: str
    """``start``, ``session``, ``questionnaire`` or ``finished``."""
    position: int
    total: int
    steps: int
    """The next session's steps."""
    started: bool
    """Whether the participant has had a session yet (the instructions come before the first)."""
    session_id: str | None
    """The session the questionnaire is about."""
    error: str
    """Why the last answer was refused ("" when it was not)."""
    debrief: tuple[tuple[int, str, str], ...] = ()
    """After the last questionnaire of a study that debriefs: (position, condition, session id)."""
    scales: tuple[tuple[str, str, str], ...] = SCALES
    tlx_min: int = TLX_MIN
    """A scale's lowest answer (the form's range is the vocabulary's)."""
    tlx_max: int = TLX_MAX


#: The measures as the results page says them (times in seconds; the export keeps its units).
SHOWN_MEASURES = {**MEASURES, "median_response_ms": "median response time (s)"}
#: The results page's table of rows: (column, heading); the TLX subscales share one cell.
ROW_COLUMNS = (
    ("participant", "participant"),
    ("condition", "condition"),
    ("position", "position"),
    ("steps", "steps"),
    ("interventions", "interventions"),
    ("intervention_ratio", "intervention ratio"),
    ("agreement", "agreement"),
    ("final_performance", "final performance"),
    ("median_response_ms", "median response (s)"),
    ("time_to_finish_s", "time to finish (s)"),
    ("tlx", "raw TLX"),
)


@dataclass(frozen=True, slots=True)
class StudyResultsPage(View):
    """A study's results for its researcher: the figure, mean ± sd per condition, the tests, the rows."""

    template: ClassVar[str] = "study_results.html"
    id: str
    name: str
    participants: int
    """How many are enrolled."""
    planned: int
    conditions: list[str]
    summary: dict[str, dict[str, str]]
    """Per condition, per measure: "mean ± sd (n)"."""
    comparisons: list[dict[str, object]]
    rows: list[dict[str, str]]
    """Each row's cells by the columns of :data:`ROW_COLUMNS`, its ``session_id`` and ``scales``."""
    left_out: str = ""
    """What the rows leave out and why, in one sentence (empty: nothing)."""
    measures: tuple[tuple[str, str], ...] = tuple(SHOWN_MEASURES.items())
    columns: tuple[tuple[str, str], ...] = ROW_COLUMNS


#: The longest a form may say a scale was set before it was sent (a day; longer is not a form's).
LONGEST_SET_BEFORE_MS = 86_400_000


def page_ms(text: str) -> float | None:
    """A time on the page's own clock (``performance.now()``: milliseconds since the page loaded,
    never turned back), or ``None`` when the field is empty or not such a time."""
    if not text or len(text) > 20:
        return None
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) and value >= 0 else None


def set_times(form: dict[str, str], received: datetime) -> dict[str, str]:
    """When the participant set each scale, on the server's clock, as UTC ISO: the form gives the
    page's clock when each scale was set (``set_<scale>``) and when it was sent (``sent``); a scale
    was set that long before the server received the answer. A browser's wall clock is never read,
    so a participant's wrong clock or time zone cannot move the times. A scale without such a time
    (empty, not a number, after the sending, or a day before it) is left out: not set."""
    sent = page_ms(form.get("sent", ""))
    if sent is None:
        return {}
    times: dict[str, str] = {}
    for name in TLX_SCALES:
        at = page_ms(form.get(f"set_{name}", ""))
        if at is not None and 0 <= sent - at <= LONGEST_SET_BEFORE_MS:
            times[name] = (received - timedelta(milliseconds=sent - at)).isoformat()
    return times


def _see(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=status.HTTP_303_SEE_OTHER)


@join.get("/study/join")
def join_by_link(
    request: Request,
    accounts: AccountsDep,
    settings: SettingsDep,
    studies: StudiesDep,
    templates: TemplatesDep,
    token: str = "",
) -> Response:
    """A participant's one-time link: signs them in (once) and starts their path."""
    signed = accounts.use_link(token)
    found = None if signed is None else studies.participant_of(signed.session.user.username)
    if signed is None or found is None:
        detail = "this study link was used already or is not valid: ask the researcher for a new one"
        ctx = {"title": "Link not valid", "detail": detail, "back": None}
        return templates.TemplateResponse(request, "message.html", ctx, status_code=404)
    return signed_in(request, settings, signed, f"/studies/{found.study_id}/participate")


def _participant_code(studies: StudyService, study_id: str, username: str) -> str:
    for p in studies.store.studies.participants(study_id):
        if p.username == username:
            return p.code
    raise HTTPException(status.HTTP_404_NOT_FOUND, "you do not take part in this study")


@router.get("/studies/{study_id}/participate", response_class=HTMLResponse)
def participate(
    request: Request,
    study_id: str,
    user: UserDep,
    studies: StudiesDep,
    templates: TemplatesDep,
    error: str = "",
) -> Response:
    """Where the participant is; a running session is its live page (resumed if it was paused)."""
    with study_errors():
        study, design = studies.design(study_id)
        code = _participant_code(studies, study_id, user.user.username)
        now = studies.progress(study_id, code)
        if now.stage == "session" and now.session is not None:
            info, _tie, _created = studies.next_session(study_id, code)
            return _see(f"/sessions/{info.id}")
    started = bool(studies.store.studies.sessions(study_id, code))
    condition = now.condition
    steps = 0
    if condition is not None:
        steps = design.practice_steps if now.position == 0 else design.condition(condition).steps
    session_id = None if now.session is None else now.session.session_id
    told: tuple[tuple[int, str, str], ...] = ()
    if now.stage == "finished" and design.debrief:
        ties = studies.store.studies.sessions(study_id, code)
        told = tuple((t.position, t.condition, t.session_id) for t in ties if t.position > 0)
    page = ParticipantPage(
        study, code, now.stage, now.position, now.total, steps, started, session_id, error[:200], told
    )
    return show(request, templates, page)


@router.post("/studies/{study_id}/participate/next")
def start_next(study_id: str, user: UserDep, studies: StudiesDep) -> Response:
    """Start the participant's next session and go to its live page."""
    with study_errors():
        code = _participant_code(studies, study_id, user.user.username)
        try:
            info, _tie, _created = studies.next_session(study_id, code)
        except StudyConflict:  # a questionnaire is owed: the page asks for it
            return _see(f"/studies/{study_id}/participate")
    return _see(f"/sessions/{info.id}")


@router.post("/studies/{study_id}/participate/questionnaire")
async def answer(request: Request, study_id: str, user: UserDep, studies: StudiesDep) -> Response:
    """The NASA-TLX form: six whole numbers 0–100 (read as the API's ``QuestionnaireIn``); then
    the next step of the path."""
    received = datetime.now(UTC)
    form = await form_fields(request)
    set_at = set_times(form, received)
    unset = [QUESTIONS[name][0] for name in TLX_SCALES if name not in set_at]
    if unset:
        problem = quote(
            f"Set every scale yourself: {', '.join(unset)} {'is' if len(unset) == 1 else 'are'} not set yet"
        )
        return _see(f"/studies/{study_id}/participate?error={problem}")
    try:
        answers = QuestionnaireIn.model_validate_strings({name: form.get(name, "") for name in TLX_SCALES})
    except ValidationError as exc:
        label = QUESTIONS[str(exc.errors()[0]["loc"][0])][0]
        problem = quote(f"{label} must be a whole number from {TLX_MIN} to {TLX_MAX}")
        return _see(f"/studies/{study_id}/participate?error={problem}")
    scales = answers.scales()
    code = _participant_code(studies, study_id, user.user.username)
    tie = next(
        (t for t in studies.store.studies.sessions(study_id, code) if t.session_id == form.get("session_id")),
        None,
    )
    if tie is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "that session is not one of yours in this study")
    # Answered already (a second click): carry on.
    with study_errors(), contextlib.suppress(StudyConflict):
        studies.answer(tie.session_id, scales, set_at)
    return _see(f"/studies/{study_id}/participate")


@router.get("/sessions/{session_id}/next")
def after_session(session_id: str, studies: StudiesDep) -> Response:
    """What comes after a session: a study session's participant page, any other's review."""
    tie = studies.store.studies.session(session_id)
    if tie is None or studies.live.get(session_id).status is not Status.ENDED:
        return _see(f"/sessions/{session_id}" + ("/review" if tie is None else ""))
    return _see(f"/studies/{tie.study_id}/participate")


def _cell(value: Any) -> str:
    """A value as the results page prints it: no exponents, digits that fit the size."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    if not isinstance(value, float):
        return str(value)
    size = abs(value)
    if size >= 100:
        return f"{value:,.0f}"
    if size >= 10:
        return f"{value:.1f}"
    return f"{value:.3f}" if size >= 0.001 or value == 0 else f"{value:.1e}"


def _p(value: float) -> str:
    """A p-value as the page prints it (below 0.001: "< 0.001")."""
    if not math.isfinite(value):
        return "–"
    return "< 0.001" if value < 0.001 else f"{value:.3f}"


def _in_seconds(measure: str, value: Any) -> Any:
    """A measure's value in the page's unit (a response time in seconds, not milliseconds)."""
    if measure == "median_response_ms" and isinstance(value, float):
        return value / 1000
    return value


@research.get("/studies/{study_id}/results", response_class=HTMLResponse)
def results_page(request: Request, study_id: str, studies: StudiesDep, templates: TemplatesDep) -> Response:
    """The researcher's results: the figure, mean ± sd per condition, the tests, every row."""
    with study_errors():
        found = study_results(studies.store, study_id)
        study, design = studies.design(study_id)
    summary = {
        c: {
            m: f"{_cell(_in_seconds(m, v['mean']))} ± {_cell(_in_seconds(m, v['sd']))} (n {v['n']})"
            for m, v in per.items()
        }
        for c, per in found.summary().items()
    }
    comparisons = [
        {
            "measure": SHOWN_MEASURES.get(c.measure, c.measure),
            "a": c.a,
            "b": c.b,
            "n": c.n,
            "diff": f"{_cell(c.mean_difference)} [{_cell(c.ci95[0])}, {_cell(c.ci95[1])}]",
            "t": _cell(c.t),
            "p_t": _p(c.p_t),
            "p_w": _p(c.p_wilcoxon),
            "d_z": _cell(c.d_z),
        }
        for c in found.comparisons()
    ]
    rows = []
    for r in found.rows:
        values = r.as_dict()
        cells = {name: _cell(_in_seconds(name, values.get(name))) for name, _heading in ROW_COLUMNS}
        scales = " · ".join(f"{s} {v:g}" for s, v in r.tlx_scales.items())
        rows.append({**cells, "session_id": r.session_id or "", "scales": scales})
    enrolled = len(studies.store.studies.participants(study_id))
    page = StudyResultsPage(
        study.id,
        study.name,
        enrolled,
        design.participants,
        found.conditions,
        summary,
        comparisons,
        rows,
        found.left_out_sentence,
    )
    return show(request, templates, page)


@research.get("/studies/{study_id}/figure.png")
def figure(study_id: str, studies: StudiesDep) -> Response:
    """The results figure (PNG)."""
    with study_errors():
        found = study_results(studies.store, study_id)
    return Response(study_figure(found), media_type="image/png")
