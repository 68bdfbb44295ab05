"""HTML pages: home (the new-session form and the sessions), live supervision, review.

The routes parse the request, call the live service and show a typed view (:mod:`app.web.views`):
:class:`HomePage`, :class:`SessionsTable`, :class:`ReviewPage`, and the live page's
:class:`~app.web.fragments.LivePage`, whose parts the event stream pushes again; the words they hold
come from :mod:`app.web.present` and the sentences from :mod:`app.web.messages`. A page's form is
turned into the same :class:`~app.web.schemas.SessionCreate` body the JSON API takes. The live
page's buttons post here (``/sessions/{id}/decisions``, ``/sessions/{id}/control``); what a
decision did reaches every open page, the deciding one too, once, over the page's event stream
(:mod:`app.web.events`): the answer to the post is only a sentence for the notice line, empty when
all went well.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar, Literal

from fastapi import APIRouter, Depends, Form, Path, Query, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates
from markupsafe import escape
from pydantic import ValidationError

from app.domain import (
    NAME_MAX,
    PAGE_INPUTS,
    PAPER_CHILDREN,
    DecisionKind,
    InvalidSpec,
    LearnerName,
    Permission,
    RobotKind,
    StateSource,
    Status,
    StepInput,
)
from app.live.errors import Conflict, InvalidRequest, LimitReached, TooLate
from app.live.service import LiveService
from app.sessions.export import export_bytes
from app.store import SessionNotFound, StoreError
from app.store.studies import StudyConflict
from app.web.api.decisions import run_decision
from app.web.api.world import on_worker
from app.web.auth import Principal, UserDep, allow, page_user
from app.web.blind import SIGHTED
from app.web.coaching_views import coach_default
from app.web.deps import LiveDep, SettingsDep, StoreDep, StudiesDep, TemplatesDep
from app.web.fragments import LivePage
from app.web.login import form_fields
from app.web.messages import control_refused, export_filename, form_problems, refusal, spec_problems
from app.web.present import LEARNERS, Header, Row, chart_point, header, row, shown
from app.web.schemas import SessionCreate, SessionOut
from app.web.supervision import UNDO_REASON, undone
from app.web.views import View, show

router = APIRouter(include_in_schema=False, dependencies=[Depends(page_user), allow(Permission.SUPERVISE)])
#: The home page shows this many of the newest sessions.
HOME_SESSIONS = 50


#: The API body's fields the new-session form says its own way: the child (a profile and two
#: thresholds), coach mode (a box that is there or not) and who decides (a person). Every other
#: field of the body is an input of the same name, when the form has it.
FORM_OWN = ("child", "coach", "supervisor_kind")


def form_body(form: dict[str, str]) -> SessionCreate:
    """The API body a new-session form stands for (raises ``ValidationError``).

    Each input is read as its field's type says (``model_validate_strings``: ``"0.5"`` is a
    number for a number's field); a blank input is left out, so the field takes its default.
    """
    given = {name: text.strip() for name, text in form.items() if text.strip()}
    body: dict[str, Any] = {
        name: text
        for name, text in given.items()
        if name in SessionCreate.model_fields and name not in FORM_OWN
    }
    for name, text in given.items():  # a group's setting (``robot.kind``): the group's dict
        group, dot, key = name.partition(".")
        if dot and group in SessionCreate.model_fields and group not in FORM_OWN:
            body.setdefault(group, {})[key] = text
    body["supervisor_kind"] = "person"
    profile = given.get("profile", "high")
    if profile == "custom":
        thresholds = ("motivation_threshold", "engagement_threshold")
        body["child"] = {name: given[name] for name in thresholds if name in given}
    else:
        body["child"] = profile
    if form.get("coach_shown"):  # the form has the box: unticked is off
        body["coach"] = "true" if form.get("coach") else "false"
    if given.get("source") == StateSource.OBSERVED:  # coach mode is the simulated child's (its rule)
        body["coach"] = "false"
    if form.get("no_countdown"):
        body.pop("countdown_s", None)
    parsed = SessionCreate.model_validate_strings(body, strict=False)
    return parsed.model_copy(update={"countdown_s": None}) if form.get("no_countdown") else parsed


def newest_sessions(live: LiveService, user: Principal) -> tuple[SessionOut, ...]:
    """The newest sessions the home page lists: one's own; a researcher's: everyone's."""
    owner = None if user.may(Permission.READ_ALL) else user.user.username
    newest = live.list_sessions(owner=owner, limit=HOME_SESSIONS, newest_first=True)
    return tuple(SessionOut.model_validate(s) for s in newest)


@dataclass(frozen=True, slots=True)
class SessionsTable(View):
    """The home page's list of sessions (refreshed by htmx every few seconds)."""

    template: ClassVar[str] = "_sessions.html"
    sessions: tuple[SessionOut, ...]
    everyone: bool = False
    """The list holds everyone's sessions (a researcher's): it says whose each one is."""


@dataclass(frozen=True, slots=True)
class HomePage(View):
    """The new-session form, then the newest sessions."""

    template: ClassVar[str] = "home.html"
    sessions: tuple[SessionOut, ...]
    models: list[str]
    """The pretrained models a session may start from."""
    profiles: dict[str, tuple[float, float]]
    """The paper's children: their motivation and engagement thresholds."""
    learners: tuple[str, ...]
    learner_words: dict[str, str]
    default_countdown_s: float | None
    coach_default: bool
    form: Mapping[str, str] = field(default_factory=dict)
    """What was typed, when the form was refused (it is shown again)."""
    problems: Mapping[str, str] = field(default_factory=dict)
    """What is wrong, per field (``"form"``: the form as a whole)."""
    everyone: bool = False
    """The list holds everyone's sessions (a researcher's): it says whose each one is."""
    sources: tuple[str, ...] = StateSource.values()
    """Where the child's state may come from (``source``)."""
    robot_kinds: tuple[str, ...] = RobotKind.values()
    """Where the action may go (``robot.kind``)."""

    @classmethod
    def of(
        cls,
        live: LiveService,
        default_countdown_s: float | None,
        user: Principal,
        form: Mapping[str, str] | None = None,
        problems: Mapping[str, str] | None = None,
    ) -> HomePage:
        return cls(
            newest_sessions(live, user),
            live.shelf.names() if live.shelf else [],
            {p.value: t for p, t in PAPER_CHILDREN.items()},
            LearnerName.values(),
            LEARNERS,
            default_countdown_s,
            coach_default(user),
            {name: text[:NAME_MAX] for name, text in (form or {}).items()},  # as the inputs would take
            problems or {},
            user.may(Permission.READ_ALL),
        )


@dataclass(frozen=True, slots=True)
class ReviewPage(View):
    """A session's review, from one read of the log: counts, charts, the table."""

    template: ClassVar[str] = "review.html"
    session: Header
    steps: tuple[Row, ...]
    accepted: int
    overridden: int
    timed_out: int
    final: str | None
    """The child's final performance, as the gauges cut it (``None``: no steps)."""
    chart_json: str
    """The charts' steps as JSON for a ``<script>`` element ("<" escaped: no text can close it)."""
    observed: bool = False
    """A real child, coded by people and sensors: there is no expert to score or replay against."""

    @classmethod
    def of(cls, live: LiveService, session_id: str) -> ReviewPage:
        info = live.get(session_id)
        records = live.history(session_id)
        kinds = Counter(r.decision for r in records)
        points = [chart_point(r) for r in records]
        return cls(
            header(info),
            tuple(row(r, info) for r in records),
            kinds[DecisionKind.ACCEPTED],
            kinds[DecisionKind.OVERRIDDEN],
            kinds[DecisionKind.TIMED_OUT],
            shown(records[-1].state_after[0]) if records else None,
            json.dumps(points, separators=(",", ":")).replace("<", "\\u003c"),
            info.spec.observed,
        )


def not_found(request: Request, templates: Jinja2Templates, exc: SessionNotFound) -> Response:
    ctx = {"title": "Not found", "detail": str(exc), "back": None}
    return templates.TemplateResponse(request, "message.html", ctx, status_code=404)


def answer(
    request: Request, templates: Jinja2Templates, session_id: str, text: str, code: int = 200
) -> Response:
    """What a post from the live page gets: the notice's sentence (htmx) or the page again."""
    if request.headers.get("HX-Request"):
        return HTMLResponse(str(escape(text)), status_code=code)
    if code == 200:
        return RedirectResponse(f"/sessions/{session_id}", status_code=status.HTTP_303_SEE_OTHER)
    ctx = {"title": "Not done", "detail": text, "back": f"/sessions/{session_id}"}
    return templates.TemplateResponse(request, "message.html", ctx, status_code=code)


@router.get("/", response_class=HTMLResponse)
def home(
    request: Request,
    user: UserDep,
    live: LiveDep,
    settings: SettingsDep,
    studies: StudiesDep,
    templates: TemplatesDep,
) -> Response:
    if studies.blind(user.user.username) is not None:  # a participant: their study, nothing else
        found = studies.participant_of(user.user.username)
        if found is not None:
            return RedirectResponse(f"/studies/{found.study_id}/participate", status.HTTP_303_SEE_OTHER)
    return show(request, templates, HomePage.of(live, settings.countdown_s, user))


@router.get("/partials/sessions", response_class=HTMLResponse, dependencies=[SIGHTED])
def sessions_table(
    request: Request, user: UserDep, live: LiveDep, settings: SettingsDep, templates: TemplatesDep
) -> Response:
    table = SessionsTable(newest_sessions(live, user), user.may(Permission.READ_ALL))
    return show(request, templates, table)


@router.post("/sessions", response_class=HTMLResponse, dependencies=[SIGHTED])
async def create(
    request: Request, user: UserDep, live: LiveDep, settings: SettingsDep, templates: TemplatesDep
) -> Response:
    form = await form_fields(request)
    try:
        spec = form_body(form).spec(settings.countdown_s, default_coach=coach_default(user))
        info = await run_in_threadpool(lambda: live.create(spec, owner=user.user.username))
    except ValidationError as exc:
        problems = form_problems(exc)
    except (InvalidRequest, InvalidSpec, LimitReached) as exc:
        problems = spec_problems(str(exc))
    else:
        return RedirectResponse(f"/sessions/{info.id}", status_code=status.HTTP_303_SEE_OTHER)
    page = await run_in_threadpool(HomePage.of, live, settings.countdown_s, user, form, problems)
    return show(request, templates, page, status_code=422)


@router.get("/sessions/{session_id}", response_class=HTMLResponse)
def session_page(
    request: Request,
    session_id: str,
    user: UserDep,
    live: LiveDep,
    studies: StudiesDep,
    templates: TemplatesDep,
) -> Response:
    try:
        blind = studies.blind(user.user.username, session_id) is not None
        if live.get(session_id).status is Status.ENDED:
            if blind:  # a participant's ended study session: what comes next, not its review
                return RedirectResponse(f"/sessions/{session_id}/next", status.HTTP_303_SEE_OTHER)
            return show(request, templates, ReviewPage.of(live, session_id))
        page = LivePage.of(live.snapshot(session_id), blind=blind, viewer=user.user.username)
        return show(request, templates, page)
    except SessionNotFound as exc:
        return not_found(request, templates, exc)


@router.get("/sessions/{session_id}/review", response_class=HTMLResponse, dependencies=[SIGHTED])
def review_page(request: Request, session_id: str, live: LiveDep, templates: TemplatesDep) -> Response:
    try:
        page = ReviewPage.of(live, session_id)
    except SessionNotFound as exc:
        return not_found(request, templates, exc)
    return show(request, templates, page)


@router.get("/sessions/{session_id}/export", dependencies=[SIGHTED])
def export(
    request: Request,
    session_id: str,
    live: LiveDep,
    store: StoreDep,
    templates: TemplatesDep,
    format: Annotated[Literal["csv", "jsonl", "parquet"], Query()] = "csv",
) -> Response:
    """The session's steps as a download named after the session and its date."""
    try:
        info = live.get(session_id)
    except SessionNotFound as exc:
        return not_found(request, templates, exc)
    data, media_type = export_bytes(store, [session_id], format)
    disposition = f'attachment; filename="{export_filename(info, format)}"'
    return Response(content=data, media_type=media_type, headers={"Content-Disposition": disposition})


@router.post("/sessions/{session_id}/decisions", response_class=HTMLResponse)
async def decide(
    request: Request,
    session_id: str,
    user: UserDep,
    live: LiveDep,
    templates: TemplatesDep,
    proposal_id: Annotated[str, Form(max_length=200)] = "",
    action: Annotated[str, Form(max_length=40)] = "",
    input: Annotated[str, Form(max_length=20)] = "",
) -> Response:
    """Accept (``action`` empty) or override the proposal the page showed: the API's one way
    (:func:`~app.web.api.decisions.run_decision`). ``input``: ``key`` or ``pointer``, what the
    person pressed (empty: a pointer, a form posted without the page's script)."""
    how = page_input(input)
    if how is None:
        text = f"Not a decision: unknown input “{input}”: expected {' or '.join(PAGE_INPUTS)}."
        return answer(request, templates, session_id, text, 422)
    try:
        await run_decision(
            live, session_id, proposal_id, action or None, decided_by=user.user.username, input=how
        )
    except SessionNotFound as exc:
        return not_found(request, templates, exc)
    except TooLate as exc:  # the deadline passed, the timer is about to run the proposal
        said = str(exc)
        return answer(request, templates, session_id, f"{said[:1].upper()}{said[1:]}.", 409)
    except Conflict:
        text = refusal(await run_in_threadpool(live.snapshot, session_id), proposal_id)
        return answer(request, templates, session_id, text, status.HTTP_409_CONFLICT)
    except InvalidRequest as exc:
        return answer(request, templates, session_id, f"Not a decision: {exc}.", 422)
    return answer(request, templates, session_id, "")


def page_input(text: str) -> StepInput | None:
    """What a page says it pressed (empty: a pointer); ``None`` for anything a page cannot say."""
    if not text:
        return StepInput.POINTER
    return next((i for i in PAGE_INPUTS if i.value == text), None)


@router.post("/sessions/{session_id}/view", response_class=HTMLResponse)
def page_view(
    request: Request,
    session_id: str,
    live: LiveDep,
    templates: TemplatesDep,
    view: Annotated[str, Form(max_length=64)] = "",
    visible: Annotated[str, Form(max_length=10)] = "",
) -> Response:
    """The page named ``view`` says it is ``visible`` (``true``) or hidden (``false``)."""
    if visible not in ("true", "false"):
        text = f"Not understood: visible must be true or false, got “{visible}”."
        return answer(request, templates, session_id, text, 422)
    try:
        live.owner(session_id)
    except SessionNotFound as exc:
        return not_found(request, templates, exc)
    if not live.presence.page_visible(session_id, view, visible == "true"):
        text = "Not understood: no page of this session with that view is open (reload the page)."
        return answer(request, templates, session_id, text, 409)
    return answer(request, templates, session_id, "")


@router.post("/sessions/{session_id}/shown", response_class=HTMLResponse)
def proposal_shown(
    request: Request,
    session_id: str,
    live: LiveDep,
    templates: TemplatesDep,
    proposal_id: Annotated[str, Form(max_length=200)] = "",
) -> Response:
    """The page drew the proposal: its countdown starts now (the first report; a late one, after
    the deadline, or about a proposal no longer pending, changes nothing: ``docs/supervision.md``)."""
    try:
        live.shown(session_id, proposal_id)
    except SessionNotFound as exc:
        return not_found(request, templates, exc)
    except Conflict:
        pass  # ended meanwhile: nothing to count down
    return answer(request, templates, session_id, "")


@router.post("/sessions/{session_id}/steps/{step}/exclude", response_class=HTMLResponse)
def exclude(
    request: Request,
    session_id: str,
    step: Annotated[int, Path(ge=0, le=2**31 - 1)],
    live: LiveDep,
    templates: TemplatesDep,
) -> Response:
    """Undo learning: the robot forgets what it learnt from a step (the action ran; that stays)."""
    try:
        done = live.exclude(session_id, step, UNDO_REASON)
    except SessionNotFound as exc:
        return not_found(request, templates, exc)
    except (Conflict, StoreError) as exc:
        return answer(request, templates, session_id, f"Not undone: {exc}.", status.HTTP_409_CONFLICT)
    return answer(request, templates, session_id, undone(step, done.learner_forgets))


@router.post("/sessions/{session_id}/control", response_class=HTMLResponse)
def control(
    request: Request,
    session_id: str,
    live: LiveDep,
    studies: StudiesDep,
    templates: TemplatesDep,
    verb: Annotated[str, Form(max_length=20)] = "",
) -> Response:
    """Pause, resume or end the session (every open page hears of it over its stream)."""
    actions = {"pause": live.pause, "resume": live.resume, "end": live.end}
    if verb not in actions:
        text = f"Unknown control “{verb}”: expected pause, resume or end."
        return answer(request, templates, session_id, text, 422)
    try:
        if verb == "end":
            studies.may_end(session_id)
        actions[verb](session_id)
    except StudyConflict as exc:
        return answer(request, templates, session_id, f"Not ended: {exc}.", status.HTTP_409_CONFLICT)
    except SessionNotFound as exc:
        return not_found(request, templates, exc)
    except Conflict:
        return answer(request, templates, session_id, control_refused(verb, live.get(session_id)), 409)
    return answer(request, templates, session_id, "")


@router.post("/sessions/{session_id}/robot", response_class=HTMLResponse)
async def robot_answer(
    request: Request,
    session_id: str,
    live: LiveDep,
    templates: TemplatesDep,
    step: Annotated[int, Form(ge=0, le=2**31 - 1)],
    status: Annotated[str, Form(max_length=20)] = "",
    detail: Annotated[str, Form(max_length=500)] = "",
) -> Response:
    """The operator answers the action out: ``done`` (Done) or ``failed`` (Could not, with what
    went wrong); every page of the session hears of it over its stream."""
    try:
        await on_worker(live, live.robot_answered, session_id, step, status, detail or None)
    except SessionNotFound as exc:
        return not_found(request, templates, exc)
    except Conflict as exc:
        return answer(request, templates, session_id, f"Not answered: {exc}.", 409)
    except InvalidRequest as exc:
        return answer(request, templates, session_id, f"Not answered: {exc}.", 422)
    return answer(request, templates, session_id, "")


@router.post("/sessions/{session_id}/observers", response_class=HTMLResponse)
def observers(
    request: Request,
    session_id: str,
    live: LiveDep,
    templates: TemplatesDep,
    observers: Annotated[str, Form(max_length=2000)] = "",
) -> Response:
    """Give the session to these people (usernames, comma-separated) to code its child on the
    observer page; an empty list takes it back from everyone."""
    names = [n.strip() for n in observers.split(",") if n.strip()]
    try:
        info = live.give_to_observers(session_id, names)
    except SessionNotFound as exc:
        return not_found(request, templates, exc)
    except (InvalidRequest, StoreError) as exc:
        return answer(request, templates, session_id, f"Not given: {exc}.", 422)
    except Conflict as exc:
        return answer(request, templates, session_id, f"Not given: {exc}.", 409)
    given = ", ".join(info.observers)
    text = f"Observers: {given}." if given else "No observers: only you code the child."
    return answer(request, templates, session_id, text)
