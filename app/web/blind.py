"""The study's blind at the web's edge: the expert's pages closed to a participant (403).

A participant who takes part in a study sees no expert, coach, scorecard, replay, policy map or
progress, cannot start a session of their own, and cannot read a session's step log or export
(what the hidden learner proposed in a Wizard-of-Oz session is there) — each such route declares
``dependencies=[SIGHTED]``; the routers that are nothing else are included with it
(``app/main.py``). Who is blind, and for how long, is the study service's rule
(``StudyService.blind``, ``docs/studies.md``); ``tests/web/test_study_blind.py`` walks the list.
"""

from __future__ import annotations

from typing import Any

from fastapi import Depends, Request
from fastapi.concurrency import run_in_threadpool

from app.web.auth import Forbidden, page_user
from app.web.deps import StudiesDep


async def sighted(request: Request, studies: StudiesDep) -> None:
    """403 for a participant while the study keeps them blind.

    It runs after the router's own check where it is a route's dependency; given to a whole
    router at ``include_router`` it runs first, so it asks who it is itself then (a page's way)."""
    principal = getattr(request.state, "principal", None) or await page_user(request)
    session_id = request.path_params.get("session_id")
    where = None if session_id is None else str(session_id)
    reason = await run_in_threadpool(studies.blind, principal.user.username, where)
    if reason is not None:
        raise Forbidden(reason)


SIGHTED: Any = Depends(sighted)
"""A route's ``dependencies=[SIGHTED]``: closed to a participant under the blind."""
