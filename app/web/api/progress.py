"""A trainee's progress across sessions: ``GET /api/progress?user=`` (``docs/coaching.md``).

A signed-in trainee sees their own; a researcher (``read_all``) may ask for any person's. The
``/progress`` page (:mod:`app.web.progress`) shows the same figures.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from fastapi import Query, Response
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException

from app.domain import Permission
from app.sessions.progress import progress
from app.store import Store
from app.web.api.routing import SUPERVISE, json_response, resource_router
from app.web.auth import Forbidden, Principal, UserDep
from app.web.blind import SIGHTED
from app.web.coaching_schemas import LeftOutOut
from app.web.deps import StoreDep

router = resource_router("coaching")
Username = Annotated[str | None, Query(max_length=64, description="whose progress (default: yours)")]


class SessionProgressOut(BaseModel):
    """One session's figures."""

    model_config = ConfigDict(from_attributes=True)

    session_id: str
    name: str
    created_at: datetime
    profile: str
    steps: int
    agreement: float = Field(description="share of steps where what ran was the expert's choice")
    interventions_per_100: float
    median_response_ms: float | None = Field(description="accepts and overrides; null: none")
    left_out: list[LeftOutOut] = Field(default=[], description="steps not counted as the person's, by reason")


class ProgressOut(BaseModel):
    """``GET /api/progress``: a person's sessions, oldest first."""

    user: str
    sessions: list[SessionProgressOut]
    note: str = "the expert is the simulated child's own rule; a real child has no such rule"


def whose(store: Store, principal: Principal, user: str | None) -> str:
    """The username asked for, if the principal may see it (403 / 404 otherwise)."""
    me = principal.user.username
    if user is None or user == me:
        return me
    if not principal.may(Permission.READ_ALL):
        raise Forbidden("a trainee sees their own progress only; a researcher may see anyone's")
    if store.accounts.user(user) is None:
        raise HTTPException(404, f"no user named {user!r}")
    return user


@router.get("/progress", response_model=ProgressOut, dependencies=[*SUPERVISE, SIGHTED])
def get_progress(store: StoreDep, principal: UserDep, user: Username = None) -> Response:
    """Agreement with the expert, interventions per 100 steps and median response time, session
    by session (yours; a researcher may ask for anyone's)."""
    name = whose(store, principal, user)
    rows = [SessionProgressOut.model_validate(p) for p in progress(store, name)]
    return json_response(ProgressOut(user=name, sessions=rows))
