"""The JSON API: sessions, proposals, decisions, pause/resume/end, the step log, models, accounts.

Handlers are ``def``: FastAPI runs them in worker threads (the live layer blocks on the database
and torch); the decision is ``async def`` and awaits :func:`run_decision`, which runs it on a live
worker, as the live page's form post does. Each one parses, calls a service, and returns the
response model, serialised once (:func:`json_response`). Who may call what is checked once, by the
router's dependency (:mod:`app.web.auth`); each route declares the permission it needs with
``allow``.
"""

from __future__ import annotations

import asyncio
import json
from typing import Annotated, Literal

from fastapi import APIRouter, Depends, Path, Query, Request, Response, status
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel

from app.domain import Action, Permission
from app.live.errors import InvalidRequest
from app.live.service import LiveService
from app.live.session import Outcome
from app.sessions.export import export_bytes
from app.web.account_schemas import MeOut, UserOut
from app.web.auth import UserDep, allow, api_user
from app.web.coaching_views import coach_default
from app.web.deps import AccountsDep, LiveDep, SettingsDep, StoreDep
from app.web.schemas import (
    DecisionIn,
    DecisionOut,
    ErrorOut,
    ExclusionIn,
    ExclusionOut,
    ModelsOut,
    ProposalOut,
    SessionCreate,
    SessionOut,
    StepOut,
    model_name,
)

ExportFormat = Literal["json", "csv", "jsonl", "parquet"]
PAGE_MAX = 500

_ERRORS: dict[int | str, dict[str, object]] = {
    400: {"model": ErrorOut, "description": "a body that is not UTF-8 JSON, or an unknown host"},
    401: {"model": ErrorOut, "description": "no valid token or sign-in"},
    403: {"model": ErrorOut, "description": "the role may not do this, or a cross-site request"},
    404: {"model": ErrorOut, "description": "no such session (or another person's)"},
    409: {"model": ErrorOut, "description": "the request conflicts with the session's state"},
    413: {"model": ErrorOut, "description": "request body too large"},
    422: {"model": ErrorOut, "description": "malformed body or value out of range"},
    429: {"model": ErrorOut, "description": "too many running sessions"},
    503: {"model": ErrorOut, "description": "the database could not take the request: nothing changed"},
}
_EXPORTS: dict[str, object] = {
    "text/csv": {},
    "application/x-ndjson": {},
    "application/vnd.apache.parquet": {},
}

router = APIRouter(prefix="/api", tags=["api"], responses=_ERRORS, dependencies=[Depends(api_user)])
SUPERVISE = [allow(Permission.SUPERVISE)]


def json_response(body: BaseModel, status_code: int = 200, headers: dict[str, str] | None = None) -> Response:
    """A response model as JSON, serialised once by pydantic.

    Returned as a ``Response``, FastAPI neither validates it again (the model was validated when
    it was built) nor makes a second thread hop to do so; ``response_model`` still documents it.
    """
    return Response(
        body.model_dump_json(), status_code=status_code, media_type="application/json", headers=headers
    )


def _session(info: object, status_code: int = 200) -> Response:
    return json_response(SessionOut.model_validate(info), status_code)


@router.post(
    "/sessions", status_code=status.HTTP_201_CREATED, response_model=SessionOut, dependencies=SUPERVISE
)
def create_session(body: SessionCreate, user: UserDep, live: LiveDep, settings: SettingsDep) -> Response:
    """Create a session (yours) and make its first proposal (its countdown starts now)."""
    spec = body.spec(settings.countdown_s, default_coach=coach_default(user))
    info = live.create(spec, owner=user.user.username)
    return _session(info, status.HTTP_201_CREATED)


@router.get("/sessions", response_model=list[SessionOut], dependencies=SUPERVISE)
def list_sessions(
    request: Request,
    user: UserDep,
    live: LiveDep,
    limit: Annotated[int, Query(ge=1, le=PAGE_MAX, description="sessions per page")] = 100,
    offset: Annotated[int, Query(ge=0, le=10**9, description="sessions to skip")] = 0,
) -> Response:
    """Your sessions (a researcher's: everyone's), oldest first, a page at a time (``Link: rel=next``)."""
    owner = None if user.may(Permission.READ_ALL) else user.user.username
    page = live.list_sessions(owner=owner, limit=limit, offset=offset)
    body = [SessionOut.model_validate(info).model_dump(mode="json") for info in page]
    headers = {}
    if len(page) == limit:
        headers["Link"] = f'<{request.url.path}?limit={limit}&offset={offset + limit}>; rel="next"'
    return Response(json.dumps(body), media_type="application/json", headers=headers)


@router.get("/sessions/{session_id}", response_model=SessionOut, dependencies=SUPERVISE)
def get_session(session_id: str, live: LiveDep) -> Response:
    """One session."""
    return _session(live.get(session_id))


@router.get("/sessions/{session_id}/proposal", response_model=ProposalOut, dependencies=SUPERVISE)
def get_proposal(session_id: str, live: LiveDep) -> Response:
    """The pending proposal and its deadline; 409 when the session is paused or ended."""
    return json_response(ProposalOut.model_validate(live.proposal(session_id)))


@router.post("/sessions/{session_id}/decisions", response_model=DecisionOut, dependencies=SUPERVISE)
async def decide(session_id: str, body: DecisionIn, user: UserDep, live: LiveDep) -> Response:
    """Accept (``action`` null or the proposed one) or override the pending proposal."""
    outcome = await run_decision(
        live,
        session_id,
        body.proposal_id,
        body.action,
        decided_by=user.user.username,
        response_time_ms=body.response_time_ms,
    )
    return json_response(DecisionOut.of(outcome))


async def run_decision(
    live: LiveService,
    session_id: str,
    proposal_id: str,
    action: Action | str | None,
    *,
    decided_by: str,
    response_time_ms: float | None = None,
) -> Outcome:
    """A request's decision, the one way: :meth:`LiveService.decide` on a live worker, awaited.

    The live page's form post and a script's JSON both come here; the event loop waits on
    nothing meanwhile (the decision blocks on the commit's fsync, and that is the worker's)."""
    decided = live.submit(
        live.decide,
        session_id,
        proposal_id,
        action,
        response_time_ms=response_time_ms,
        decided_by=decided_by,
    )
    return await asyncio.wrap_future(decided)


@router.post("/sessions/{session_id}/pause", response_model=SessionOut, dependencies=SUPERVISE)
def pause(session_id: str, live: LiveDep) -> Response:
    """Stop the countdown; the proposal waits."""
    return _session(live.pause(session_id))


@router.post("/sessions/{session_id}/resume", response_model=SessionOut, dependencies=SUPERVISE)
def resume(session_id: str, live: LiveDep) -> Response:
    """Restart the countdown with a fresh deadline."""
    return _session(live.resume(session_id))


@router.post("/sessions/{session_id}/end", response_model=SessionOut, dependencies=SUPERVISE)
def end(session_id: str, live: LiveDep) -> Response:
    """End the session for good."""
    return _session(live.end(session_id))


@router.get(
    "/sessions/{session_id}/steps",
    response_model=list[StepOut],
    responses={200: {"content": _EXPORTS}},
    dependencies=SUPERVISE,
)
def steps(
    session_id: str,
    live: LiveDep,
    store: StoreDep,
    format: ExportFormat = Query("json", description="json (this schema) or storage's export columns"),
) -> list[StepOut] | Response:
    """Every executed step: ``json`` as below, ``csv``/``jsonl``/``parquet`` with storage's columns."""
    if format == "json":
        return [StepOut.model_validate(r) for r in live.history(session_id)]
    data, media_type = export_bytes(store, [session_id], format)
    headers = {"Content-Disposition": f'attachment; filename="session-{session_id}.{format}"'}
    return Response(content=data, media_type=media_type, headers=headers)


@router.post(
    "/sessions/{session_id}/steps/{step}/exclude", response_model=ExclusionOut, dependencies=SUPERVISE
)
def exclude(
    session_id: str,
    body: ExclusionIn,
    live: LiveDep,
    step: int = Path(ge=0, le=2**31 - 1, description="a step that has run"),
) -> Response:
    """Take back what the learner learnt from a step (the action ran: that stays); idempotent.

    404 for a step the session never reached, 409 for the pending one (it has not run yet).
    """
    return json_response(ExclusionOut.of(live.exclude(session_id, step, body.reason)))


# -- models and accounts ----------------------------------------------------------------------


@router.get("/models", response_model=ModelsOut, dependencies=SUPERVISE)
def models(live: LiveDep) -> Response:
    """The pretrained models a session may start from (``pretrained``: one of these names)."""
    return json_response(ModelsOut(models=live.shelf.names() if live.shelf else []))


@router.post(
    "/models",
    status_code=status.HTTP_201_CREATED,
    response_model=ModelsOut,
    dependencies=[allow(Permission.UPLOAD_MODELS)],
    openapi_extra={"requestBody": {"content": {"application/octet-stream": {}}, "required": True}},
)
async def upload_model(
    request: Request, live: LiveDep, name: Annotated[str, Depends(model_name)]
) -> Response:
    """Add a model file (``sparc retrain``'s output) under ``name``; it is checked before it is kept."""
    if live.shelf is None:
        raise InvalidRequest("this server has no models folder (SPARC_MODELS_DIR)")
    data = await request.body()
    await run_in_threadpool(live.shelf.save, name, data)
    return json_response(ModelsOut(models=live.shelf.names()), status.HTTP_201_CREATED)


@router.get("/me", response_model=MeOut, dependencies=[allow(Permission.OWN_ACCOUNT)])
def me(user: UserDep) -> Response:
    """Who the token (or the sign-in) acts as."""
    return json_response(MeOut(username=user.user.username, role=user.user.role, via=user.via))


@router.get("/users", response_model=list[UserOut], dependencies=[allow(Permission.MANAGE_USERS)])
def users(accounts: AccountsDep) -> list[UserOut]:
    """Every user (admins only; `sparc users` adds and removes them)."""
    return [UserOut.model_validate(u) for u in accounts.accounts.users()]
