"""The decision's fast path: a script's ``POST /api/sessions/{id}/decisions`` without FastAPI's machinery.

A scripted supervisor sends one request shape over and over, and FastAPI's per-request work
(routing, solving four dependencies and the body, the ``Request`` objects, the exit stacks) was a
large share of a decision's server CPU (``docs/scaling.md``, section 2). This bare
ASGI layer, inside :class:`~app.web.security.Guard` and :class:`~app.web.errors.BodySizeLimit` (so
the host check, the security headers and the body limit apply as to any request), answers that
request itself when it is certain to answer exactly as the route would, with the same code:

- the token checked lately (:func:`~app.web.auth.kept_principal`, the router check's quick path),
  the ownership check from the session in memory (:func:`~app.web.auth.touch_in_memory`) and the
  route's ``SUPERVISE`` permission (:func:`~app.web.auth.require`), in the route's order;
- the body validated by the route's schema (``DecisionIn.model_validate_json``);
- the route's one call (:func:`~app.web.api.run_decision`: ``live.decide`` and ``DecisionOut``),
  in the event loop's thread when it can start at once, else on a live worker, as the route runs it
  (``app/live/inline.py``), so the decision is committed before the answer and a repeat is answered
  as one;
- a refusal answered by the app's own exception handler for it (:mod:`app.web.errors`), so each
  status, body and header is the route's; an exception without a handler is raised, and Starlette's
  outermost layer answers 500 as it does for the route.

Anything else goes to the FastAPI app unchanged: another method, path or a query string, no bearer
token or one not checked lately (its check reads the database), a session not in memory, a content
type other than ``application/json``, and a body the schema refuses (the route answers its 422, whose
detail FastAPI builds from its own parse, with the body replayed). Switched off with
``SPARC_FAST_DECISIONS=false``.
"""

from __future__ import annotations

import inspect
import re
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from pydantic import ValidationError
from starlette.requests import Request
from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.domain import Permission
from app.web.api import run_decision
from app.web.auth import Principal, bearer_token, kept_principal, require, touch_in_memory
from app.web.deps import Services
from app.web.schemas import DecisionIn

#: The one path answered here; ``[^/]+`` is Starlette's ``{session_id}``.
PATH = re.compile(r"/api/sessions/([^/]+)/decisions")
JSON = b"application/json"


@dataclass(slots=True)
class FastStats:
    """What the fast path did: requests it answered, and why the others of its path went on."""

    served: int = 0
    passed: Counter[str] = field(default_factory=Counter)


@dataclass(frozen=True, slots=True)
class _Candidate:
    services: Services
    principal: Principal
    session_id: str


class FastDecisions:
    """Answer a script's decision without FastAPI's routing, or hand the request on unchanged."""

    def __init__(self, app: ASGIApp, *, stats: FastStats | None = None) -> None:
        self.app = app
        self.stats = stats if stats is not None else FastStats()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or (match := PATH.fullmatch(scope["path"])) is None:
            await self.app(scope, receive, send)
            return
        found = _candidate(scope, match.group(1))
        if isinstance(found, str):
            self.stats.passed[found] += 1
            await self.app(scope, receive, send)
            return
        body = await _read(receive)
        if body is None:  # the client went away (or BodySizeLimit answered 413): nothing to say
            return
        try:
            decision = DecisionIn.model_validate_json(body)
        except ValidationError:
            self.stats.passed["invalid body"] += 1
            await self.app(scope, _replay(body, receive), send)
            return
        try:
            response = await self._decide(found, decision)
        except _NotInMemory:
            self.stats.passed["not in memory"] += 1
            await self.app(scope, _replay(body, receive), send)
            return
        except Exception as exc:
            response = await _refusal(scope, receive, exc)
        self.stats.served += 1
        await response(scope, receive, send)

    async def _decide(self, found: _Candidate, decision: DecisionIn) -> Response:
        services, principal, session_id = found.services, found.principal, found.session_id
        # The route's order: the router's check (who, then ownership), the route's permission, the call.
        if not touch_in_memory(services, principal, session_id, "POST"):
            raise _NotInMemory  # unloaded since the first look
        require(principal, Permission.SUPERVISE)
        username = principal.user.username
        live = services.live
        return await services.inline.call(
            session_id, run_decision, live, session_id, decision, username, action=decision.action
        )


class _NotInMemory(Exception):
    """The session left memory between the first look and the check: the route reads its owner."""


def _candidate(scope: Scope, session_id: str) -> _Candidate | str:
    """The request's principal and session if the fast path may answer it, else why not."""
    if scope["method"] != "POST":
        return "method"
    if scope.get("query_string") or scope.get("root_path"):
        return "query string or root path"
    authorization = content_type = None
    for name, value in scope["headers"]:  # the first of each, as Starlette's ``headers.get``
        if name == b"authorization" and authorization is None:
            authorization = value
        elif name == b"content-type" and content_type is None:
            content_type = value
    if content_type != JSON:
        return "content type"
    services: Services | None = getattr(scope["app"].state, "services", None)
    if services is None:
        return "no lifespan"
    token = bearer_token(None if authorization is None else authorization.decode("latin-1"))
    principal = kept_principal(services, token)
    if principal is None:
        return "token not kept"
    if services.live.registry.get(session_id) is None:
        return "not in memory"
    return _Candidate(services, principal, session_id)


async def _read(receive: Receive) -> bytes | None:
    """The whole request body, or ``None`` if the client disconnected first."""
    chunks = []
    while True:
        message = await receive()
        if message["type"] == "http.disconnect":
            return None
        chunks.append(message.get("body", b""))
        if not message.get("more_body", False):
            return b"".join(chunks)


def _replay(body: bytes, receive: Receive) -> Receive:
    """A ``receive`` that gives the body already read, then whatever the client sends next."""
    given = False

    async def again() -> Message:
        nonlocal given
        if given:
            return await receive()
        given = True
        return {"type": "http.request", "body": body, "more_body": False}

    return again


async def _refusal(scope: Scope, receive: Receive, exc: Exception) -> Response:
    """The app's own answer to ``exc`` (its exception handler, found as Starlette finds it)."""
    handlers: dict[Any, Any] = scope["app"].exception_handlers
    handler = next((handlers[kind] for kind in type(exc).__mro__ if kind in handlers), None)
    if handler is None:
        raise exc
    response = handler(Request(scope, receive), exc)  # ours are all ``async def``
    if inspect.isawaitable(response):
        response = await response
    assert isinstance(response, Response)
    return response
