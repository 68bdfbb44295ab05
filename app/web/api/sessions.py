"""Sessions: create one, list them, read one, pause, resume and end it (``docs/api.md``, "Sessions").

Handlers are ``def``: FastAPI runs them in worker threads (the live layer blocks on the database
and torch). Each one parses, calls the live service, and returns the session, serialised once
(:func:`~app.web.api.routing.json_response`).
"""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import Query, Request, Response, status

from app.domain import Permission
from app.store import SessionInfo
from app.web.api.routing import SUPERVISE, json_response, resource_router
from app.web.auth import UserDep
from app.web.blind import SIGHTED, BlindDep
from app.web.coaching_views import coach_default
from app.web.deps import LiveDep, SettingsDep, StudiesDep
from app.web.schemas import SessionCreate, SessionOut

PAGE_MAX = 500
"""The most sessions one page of ``GET /api/sessions`` holds."""

router = resource_router("sessions")


def session_response(info: SessionInfo, status_code: int = 200, *, blind: bool = False) -> Response:
    """A session as the API shows it (``blind``: as a study's participant reads it)."""
    out = SessionOut.model_validate(info)
    return json_response(out.blinded() if blind else out, status_code)


@router.post(
    "/sessions",
    status_code=status.HTTP_201_CREATED,
    response_model=SessionOut,
    dependencies=[*SUPERVISE, SIGHTED],
)
def create_session(body: SessionCreate, user: UserDep, live: LiveDep, settings: SettingsDep) -> Response:
    """Create a session (yours) and make its first proposal (its countdown starts now)."""
    spec = body.spec(settings.countdown_s, default_coach=coach_default(user))
    info = live.create(spec, owner=user.user.username)
    return session_response(info, status.HTTP_201_CREATED)


@router.get("/sessions", response_model=list[SessionOut], dependencies=SUPERVISE)
def list_sessions(
    request: Request,
    user: UserDep,
    live: LiveDep,
    studies: StudiesDep,
    limit: Annotated[int, Query(ge=1, le=PAGE_MAX, description="sessions per page")] = 100,
    offset: Annotated[int, Query(ge=0, le=10**9, description="sessions to skip")] = 0,
) -> Response:
    """Your sessions (a researcher's: everyone's), oldest first, a page at a time (``Link: rel=next``)."""
    owner = None if user.may(Permission.READ_ALL) else user.user.username
    page = live.list_sessions(owner=owner, limit=limit, offset=offset)
    kept = studies.blind_to(user.user.username, (info.id for info in page))
    shown = (SessionOut.model_validate(info) for info in page)
    body = [(out.blinded() if out.id in kept else out).model_dump(mode="json") for out in shown]
    headers = {}
    if len(page) == limit:
        headers["Link"] = f'<{request.url.path}?limit={limit}&offset={offset + limit}>; rel="next"'
    return Response(json.dumps(body), media_type="application/json", headers=headers)


@router.get("/sessions/{session_id}", response_model=SessionOut, dependencies=SUPERVISE)
def get_session(session_id: str, live: LiveDep, blind: BlindDep) -> Response:
    """One session."""
    return session_response(live.get(session_id), blind=blind)


@router.post("/sessions/{session_id}/pause", response_model=SessionOut, dependencies=SUPERVISE)
def pause_session(session_id: str, live: LiveDep, blind: BlindDep) -> Response:
    """Stop the countdown; the proposal waits."""
    return session_response(live.pause(session_id), blind=blind)


@router.post("/sessions/{session_id}/resume", response_model=SessionOut, dependencies=SUPERVISE)
def resume_session(session_id: str, live: LiveDep, blind: BlindDep) -> Response:
    """Restart the countdown with a fresh deadline."""
    return session_response(live.resume(session_id), blind=blind)


@router.post("/sessions/{session_id}/end", response_model=SessionOut, dependencies=SUPERVISE)
def end_session(session_id: str, live: LiveDep, studies: StudiesDep, blind: BlindDep) -> Response:
    """End the session for good (409 for a study session before its steps: it ends itself)."""
    studies.may_end(session_id)
    return session_response(live.end(session_id), blind=blind)
