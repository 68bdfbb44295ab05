"""The study's blind at the web's edge: the expert's pages closed to a participant (403), and
the JSON a participant may read told without what would give the condition away.

A participant who takes part in a study sees no expert, coach, scorecard, replay, policy map or
progress, cannot start a session of their own, and cannot read a session's step log or export
(what the hidden learner proposed in a Wizard-of-Oz session is there) — each such route declares
``dependencies=[SIGHTED]``; the routers that are nothing else are included with it
(``app/main.py``). Who is blind, and for how long, is the study service's rule
(``StudyService.blind``, ``docs/studies.md``); ``tests/web/test_study_blind.py`` walks the list.

The routes a participant needs — a session, its proposal, a decision, the JSON event stream, the
study's ``next`` and their own progress — answer them as the page would show it: each route takes
:data:`BlindDep` and sends the body's ``blinded()`` view when it is true (no learner, condition or
child's thresholds; nothing of a Wizard-of-Oz session's hidden learner: ``app/web/schemas.py``).
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, Request
from fastapi.concurrency import run_in_threadpool

from app.web.auth import Forbidden, UserDep, page_user
from app.web.deps import StudiesDep


def path_session(request: Request) -> str | None:
    """The session the request's path names (``/…/{session_id}/…``), or ``None``."""
    session_id = request.path_params.get("session_id")
    return None if session_id is None else str(session_id)


async def sighted(request: Request, studies: StudiesDep) -> None:
    """403 for a participant while the study keeps them blind.

    It runs after the router's own check where it is a route's dependency; given to a whole
    router at ``include_router`` it runs first, so it asks who it is itself then (a page's way)."""
    principal = getattr(request.state, "principal", None) or await page_user(request)
    reason = await run_in_threadpool(studies.blind, principal.user.username, path_session(request))
    if reason is not None:
        raise Forbidden(reason)


SIGHTED: Any = Depends(sighted)
"""A route's ``dependencies=[SIGHTED]``: closed to a participant under the blind."""


async def kept_blind(request: Request, user: UserDep, studies: StudiesDep) -> bool:
    """Whether the person reads the path's session (or, without one, any) as a study's
    participant under the blind."""
    return await run_in_threadpool(studies.blind, user.user.username, path_session(request)) is not None


BlindDep = Annotated[bool, Depends(kept_blind)]
"""A route's parameter: true when its answer must be the ``blinded()`` view."""
