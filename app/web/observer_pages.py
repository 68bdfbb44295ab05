"""The observer page: a second person in the room codes a real child (``docs/robots.md``).

``/sessions/{id}/observe`` shows three sliders (performance, engagement, motivation), the session's
status, what the robot is doing now, the notice line and the emergency stop; it follows the session
over its own stream (``/sessions/{id}/observe/stream``), whose fragments are
:func:`~app.web.fragments.observer_changes`. Its posts (an observation, the emergency stop) run on
a live worker, as the JSON API's do (:mod:`app.web.api.world`).

Every route here is one a session's observers may call (:func:`~app.web.auth.for_observers`: the
people the owner gave it to) as well as its owner; the emergency stop is the supervisor's page's
too. A session the person was not given is 404, as a missing one.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Annotated, ClassVar

from fastapi import APIRouter, Depends, Form, Request, status
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.sse import EventSourceResponse, ServerSentEvent
from fastapi.templating import Jinja2Templates
from markupsafe import escape

from app.domain import STATE_NAMES, ObservedBy, Permission, Status
from app.live.broker import Subscription
from app.live.errors import Conflict, InvalidRequest
from app.live.snapshot import Snapshot
from app.store import SessionInfo
from app.web.api.world import on_worker
from app.web.auth import UserDep, allow, for_observers, page_user
from app.web.deps import LiveDep, TemplatesDep
from app.web.events import FragmentStream, subscription
from app.web.fragments import Ended, ObserverBar, WorldAction, WorldChild, observer_changes
from app.web.views import Fragment, View, show

router = APIRouter(include_in_schema=False, dependencies=[Depends(page_user), allow(Permission.OBSERVE)])

#: How much a key (q/a, w/s, e/d) or a "Mark outcome" button moves a value.
NUDGE = 0.1
#: Where the sliders start before anyone has coded the child.
MIDDLE = 0.5


@dataclass(frozen=True, slots=True)
class Slider:
    """One of the three values the observer codes, with its keys."""

    name: str
    value: float
    up: str
    down: str


@dataclass(frozen=True, slots=True)
class ObserverPage(View):
    """The observer page: the bar, the sliders, the child as last coded, the robot's action."""

    template: ClassVar[str] = "observe.html"
    bar: ObserverBar
    child: WorldChild
    action: WorldAction
    sliders: tuple[Slider, ...]
    robot: str
    nudge: float = NUDGE

    @classmethod
    def of(cls, snap: Snapshot) -> ObserverPage:
        info = snap.session
        values = snap.latest.state if snap.latest is not None else (MIDDLE,) * len(STATE_NAMES)
        keys = (("q", "a"), ("w", "s"), ("e", "d"))
        sliders = tuple(
            Slider(name, round(v, 2), up, down)
            for name, v, (up, down) in zip(STATE_NAMES, values, keys, strict=True)
        )
        return cls(
            ObserverBar.of(info),
            WorldChild.of(True, snap.latest),
            WorldAction.of(info.id, snap.performing, snap.proposal),
            sliders,
            info.spec.robot.kind.value,
        )

    def fragments(self) -> list[Fragment]:
        """The stream's first events: the bar, the child, the robot's action (and the end)."""
        parts: list[Fragment] = [self.bar, self.child, self.action]
        return [*parts, Ended()] if self.bar.session.ended else parts


def refused(info: SessionInfo) -> str | None:
    """Why the session cannot be coded (ended, or its child is simulated), or ``None``."""
    if info.status is Status.ENDED:
        return "This session has ended: its child can no longer be coded."
    if not info.spec.observed:
        return (
            "This session's child is simulated: there is no child to code "
            "(start a session with an observed child)."
        )
    return None


def message(request: Request, templates: Jinja2Templates, title: str, detail: str, code: int) -> Response:
    ctx = {"title": title, "detail": detail, "back": None}
    return templates.TemplateResponse(request, "message.html", ctx, status_code=code)


def said(request: Request, templates: Jinja2Templates, back: str, text: str, code: int = 200) -> Response:
    """What a post gets: the notice's sentence (htmx), else back to the page (or why not)."""
    if request.headers.get("HX-Request"):
        return HTMLResponse(str(escape(text)), status_code=code)
    if code == 200:
        return RedirectResponse(back, status_code=status.HTTP_303_SEE_OTHER)
    ctx = {"title": "Not done", "detail": text, "back": back}
    return templates.TemplateResponse(request, "message.html", ctx, status_code=code)


@dataclass(frozen=True, slots=True)
class GivenSessions(View):
    """An observer's home: the sessions not ended that were given to them, each to its observer page."""

    template: ClassVar[str] = "observe_home.html"
    sessions: tuple[SessionInfo, ...]


@router.get("/observe", response_class=HTMLResponse)
def given_sessions(request: Request, user: UserDep, live: LiveDep, templates: TemplatesDep) -> Response:
    """The sessions given to the person who asks (an observer's first page after signing in)."""
    me = user.user.username
    given = [
        info
        for info in live.list_sessions()
        if me in info.observers and info.status is not Status.ENDED and info.spec.observed
    ]
    return show(request, templates, GivenSessions(tuple(given)))


@router.get("/sessions/{session_id}/observe", response_class=HTMLResponse)
@for_observers
def observe_page(request: Request, session_id: str, live: LiveDep, templates: TemplatesDep) -> Response:
    """The observer page; 409 (said on the page) for an ended session or a simulated child."""
    info = live.get(session_id)
    why = refused(info)
    if why is not None:
        return message(request, templates, "Nothing to code", why, status.HTTP_409_CONFLICT)
    return show(request, templates, ObserverPage.of(live.snapshot(session_id)))


@router.post("/sessions/{session_id}/observe", response_class=HTMLResponse)
@for_observers
async def observe(
    request: Request,
    session_id: str,
    user: UserDep,
    live: LiveDep,
    templates: TemplatesDep,
    performance: Annotated[float, Form(ge=0.0, le=1.0)],
    engagement: Annotated[float, Form(ge=0.0, le=1.0)],
    motivation: Annotated[float, Form(ge=0.0, le=1.0)],
) -> Response:
    """One observation of the child, coded by the person signed in: the next proposal is made on it."""
    back = f"/sessions/{session_id}/observe"
    state = (performance, engagement, motivation)
    try:
        await on_worker(
            live, live.observe, session_id, state, source=ObservedBy.OBSERVER, coder=user.user.username
        )
    except Conflict as exc:
        return said(request, templates, back, f"Not sent: {exc}.", status.HTTP_409_CONFLICT)
    except InvalidRequest as exc:
        return said(request, templates, back, f"Not sent: {exc}.", 422)
    return said(request, templates, back, "")


@router.post("/sessions/{session_id}/stop", response_class=HTMLResponse)
@for_observers
async def emergency_stop(
    request: Request,
    session_id: str,
    user: UserDep,
    live: LiveDep,
    templates: TemplatesDep,
    page: Annotated[str, Form(max_length=20)] = "",
) -> Response:
    """The emergency stop (the supervisor's page and the observer page): the robot is told to stop,
    the session pauses, and every page of it says so."""
    back = f"/sessions/{session_id}/observe" if page == "observe" else f"/sessions/{session_id}"
    try:
        await on_worker(live, live.emergency_stop, session_id, by=user.user.username)
    except Conflict as exc:
        return said(request, templates, back, f"Not stopped: {exc}.", status.HTTP_409_CONFLICT)
    return said(request, templates, back, "")


# == the observer page's stream ======================================================================


#: The observer page's stream (its parts: :class:`ObserverPage`).
OBSERVER_PAGE = FragmentStream(
    whole=lambda snap: ObserverPage.of(snap).fragments(), changed=observer_changes, key="observer"
)
observer_snapshot = OBSERVER_PAGE.snapshot
observer_events = OBSERVER_PAGE.events


@router.get("/sessions/{session_id}/observe/stream", response_class=EventSourceResponse)
@for_observers
async def observer_stream(
    request: Request,
    session_id: str,
    sub: Annotated[Subscription, Depends(subscription)],
    live: LiveDep,
    templates: TemplatesDep,
) -> AsyncIterator[ServerSentEvent]:
    """The observer page's stream: its fragments, by the names of their places. An observer page
    is not a supervisor's: it does not count as a page watching the countdown."""
    async for event in OBSERVER_PAGE.follow(request, live, sub, session_id, templates.env):
        yield event
