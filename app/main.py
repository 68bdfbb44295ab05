"""The web app: ``create_app(settings)``; nothing is opened until the lifespan runs.

Nothing is built at import: ``sparc serve`` (and the tests) call :func:`create_app`; to run it
under another server, ``uvicorn --factory app.main:create_app``.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates
from starlette.types import ASGIApp, Receive, Scope, Send

from app.config import Settings
from app.domain import Role
from app.live.clock import Clock
from app.store import StoreError
from app.studies.service import participant_name
from app.web import (
    api,
    blind,
    docs,
    events,
    login,
    observer_pages,
    openapi,
    pages,
    people,
    progress,
    research_pages,
    review,
    study_pages,
    views,
)
from app.web.errors import BodySizeLimit, install_error_handlers
from app.web.lifespan import make_lifespan
from app.web.security import Guard

ROOT = Path(__file__).resolve().parent.parent


def _signed_in(request: Request) -> dict[str, Any]:
    # Every page's template sees who is signed in and the CSRF token its forms and scripts send;
    # for a study's participant, that they are blind now (the bar offers no progress page) and
    # the name they know themselves by ("P01 · the study"), not their link account's.
    principal = getattr(request.state, "principal", None)
    if principal is None:
        return {"user": None, "csrf_token": None, "blind": False, "shown_name": None}
    username = principal.user.username
    services = getattr(request.app.state, "services", None)
    blind, shown = False, username
    if services is not None and principal.user.role is Role.TRAINEE:
        try:
            participant = services.studies.participant_of(username)
            if participant is not None:
                blind = services.studies.blind(username) is not None
                if participant.by_link:
                    study, _design = services.studies.design(participant.study_id)
                    shown = participant_name(participant.code, study.name)
        except StoreError:  # the page that says the database is unavailable must still render
            blind = True  # and, not knowing, offers no page that might be closed
    return {"user": principal.user, "csrf_token": principal.csrf_token, "blind": blind, "shown_name": shown}


class Studio(FastAPI):
    """FastAPI behind our two bare ASGI layers, outermost first: the guard, then the body limit.

    They run in front of the whole of FastAPI's own stack (its error layer, Starlette's app), not
    inside it as ``add_middleware`` would put them, so that every answer passes the guard, a 500
    from Starlette's error layer too (it gets the security headers), and a body too large is
    refused before anything of FastAPI's runs. The later limits on a request's body (its time)
    go beside the body limit.
    """

    front: ASGIApp
    """The guard, then the body limit, then :meth:`behind`."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        scope["app"] = self  # as Starlette's own ``__call__`` sets it: the layers read the state
        await self.front(scope, receive, send)

    async def behind(self, scope: Scope, receive: Receive, send: Send) -> None:
        """FastAPI's stack, as a plain FastAPI app would run the request."""
        await super().__call__(scope, receive, send)

    def put_in_front(self, settings: Settings) -> None:
        """Build :attr:`front` (once, at creation)."""
        overrides = {"/api/models": settings.max_model_bytes}
        inner = BodySizeLimit(self.behind, max_bytes=settings.max_body_bytes, overrides=overrides)
        self.front = Guard(inner, allowed_hosts=settings.allowed_hosts)  # outermost: runs first


def create_app(settings: Settings | None = None, *, clock: Clock | None = None) -> Studio:
    """The SPARC Studio server; ``clock`` lets tests drive the countdowns by hand."""
    settings = settings or Settings()
    app = Studio(
        title="SPARC Studio",
        version="0.1.0",
        docs_url=None,
        redoc_url=None,
        lifespan=make_lifespan(settings, clock),
        # FastAPI's native OpenTelemetry asks the global providers on every request whether they
        # were configured (about 20-40 µs per request, docs/scaling.md); we configure none.
        telemetry={"tracing": False, "metrics": False, "logs": False},
        generate_unique_id_function=openapi.operation_id,
    )
    # FastAPI's way to change the document it serves ("Extending OpenAPI"): app/web/openapi.py.
    app.openapi = partial(openapi.document, app)  # type: ignore[method-assign]
    app.state.settings = settings
    templates = Jinja2Templates(env=views.environment(ROOT / "templates"), context_processors=[_signed_in])
    app.state.templates = templates
    app.state.reviews = review.ReviewCache()
    install_error_handlers(app)
    app.put_in_front(settings)
    for router in (
        *api.ROUTERS,
        events.router,
        events.page_router,
        login.router,
        login.account,
        pages.router,
        observer_pages.router,
        docs.router,
        review.router,
        study_pages.join,
        study_pages.router,
        study_pages.research,
        research_pages.router,
        people.router,
    ):
        app.include_router(router)
    app.include_router(progress.router, dependencies=[blind.SIGHTED])  # the expert's page (the blind)
    app.mount("/static", StaticFiles(directory=ROOT / "static"), name="static")
    return app
