"""The JSON API (``docs/api.md``), one router per resource, each in its module.

``sessions`` (create, list, read, pause, resume, end), ``decisions`` (the pending proposal and
the answer to it), ``steps`` (the step log, taking back a step's learning), ``models`` (the
pretrained models), ``accounts`` (who is asking, the users), ``scorecard`` and ``progress``
(coaching), ``studies``, ``world`` (a real session's observations, robot and emergency stop);
what they share is in :mod:`app.web.api.routing`. The event stream that follows a session,
``/api/sessions/{id}/events``, is :mod:`app.web.events`. A route's function name is its operation
id in the OpenAPI document (:mod:`app.web.openapi`), so each reads as a verb.
"""

from __future__ import annotations

from fastapi import APIRouter

from app.web.api import accounts, decisions, models, progress, scorecard, sessions, steps, studies, world

ROUTERS: tuple[APIRouter, ...] = (
    sessions.router,
    decisions.router,
    steps.router,
    models.router,
    accounts.router,
    scorecard.router,
    progress.router,
    studies.router,
    world.router,
)
"""Every resource's router, in the order the OpenAPI document lists them."""
