"""Errors as JSON ``{"detail": ...}`` (or a page) with the right status, and the request body size limit."""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterable, Iterator
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match, Route
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.live.errors import Conflict, InvalidRequest, LimitReached
from app.store import InvalidSpec, SessionNotFound, StepNotFound, StorageUnavailable, StoreError
from app.web.auth import Forbidden, NotSignedIn

log = logging.getLogger(__name__)


def _json(status: int, detail: Any, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse({"detail": detail}, status_code=status, headers=headers)


#: How long a client should wait before retrying a request the storage could not take (seconds).
RETRY_AFTER_S = 5


def _is_page(request: Request) -> bool:
    return not request.url.path.startswith(("/api", "/openapi.json"))


def _json_safe(value: Any) -> Any:
    """A copy that JSON can write: non-finite floats (``NaN``, ``Infinity``, ``1e400``) become
    their text, and a text with a lone UTF-16 surrogate (``"\\ud800"`` in a request's JSON, which
    UTF-8 cannot encode) shows it escaped, as ``\\ud800``."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, str):
        return value.encode("utf-8", "backslashreplace").decode("utf-8")
    if isinstance(value, dict):
        return {_json_safe(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def _page(request: Request, name: str, status: int, **ctx: Any) -> Response | None:
    """The error as a page, for a page's request (``None`` for the API)."""
    templates: Jinja2Templates | None = getattr(request.app.state, "templates", None)
    if templates is None or not _is_page(request):
        return None
    return templates.TemplateResponse(request, name, ctx, status_code=status)


async def _not_found(request: Request, exc: Exception) -> Response:
    return _page(request, "message.html", 404, title="Not found", detail=str(exc), back=None) or _json(
        404, str(exc)
    )


def _plain(status: int, headers: dict[str, str] | None = None) -> Any:
    async def handler(_request: Request, exc: Exception) -> Response:
        return _json(status, str(exc), headers)

    return handler


async def _malformed(_request: Request, exc: Exception) -> Response:
    assert isinstance(exc, RequestValidationError)
    # FastAPI's own handler echoes the input: a non-finite float or a lone surrogate in it made a 500.
    return _json(422, _json_safe(jsonable_encoder(exc.errors(), custom_encoder={float: _json_safe})))


async def _not_signed_in(_request: Request, exc: Exception) -> Response:
    assert isinstance(exc, NotSignedIn)
    if exc.page is not None:
        return RedirectResponse(f"/login?next={exc.page}", status_code=303)
    return _json(401, exc.detail, {"WWW-Authenticate": 'Bearer realm="sparc"'})


async def _http_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, StarletteHTTPException)
    headers = dict(exc.headers or {})
    if exc.status_code == 405:  # Starlette names only the first route's methods of the path
        headers["Allow"] = ", ".join(sorted(allowed_methods(request.app.routes, request.scope)))
    if exc.status_code == 404 and "text/html" in request.headers.get("accept", ""):
        # An unknown address typed or followed in a browser gets a page; a script, JSON.
        detail = f"There is no page at {request.url.path[:200]}."
        shown = _page(request, "message.html", 404, title="Not found", detail=detail, back=None)
        if shown is not None:
            return shown
    return _json(exc.status_code, exc.detail, headers)


async def _unavailable(request: Request, exc: Exception) -> Response:
    log.error("storage unavailable on %s %s: %s", request.method, request.url.path, exc)
    headers = {"Retry-After": str(RETRY_AFTER_S)}
    detail = f"the database could not take this request, so nothing was changed: {exc}"
    shown = _page(request, "error.html", 503, detail=detail)
    if shown is not None:
        shown.headers.update(headers)
        return shown
    return _json(503, detail, headers)


def install_error_handlers(app: FastAPI) -> None:
    """Map the live, storage and access errors to 401, 403, 404, 405, 409, 422, 429 and 503."""
    handlers: dict[type[Exception], Any] = {
        SessionNotFound: _not_found,
        StepNotFound: _not_found,
        Conflict: _plain(409),
        InvalidRequest: _plain(422),
        InvalidSpec: _plain(422),
        RequestValidationError: _malformed,
        NotSignedIn: _not_signed_in,
        Forbidden: _plain(403),
        LimitReached: _plain(429, {"Retry-After": "30"}),
        StorageUnavailable: _unavailable,
        StarletteHTTPException: _http_error,
        # Any other storage error a user can act on (e.g. ending twice a different way) is a conflict.
        StoreError: _plain(409),
    }
    for kind, handler in handlers.items():
        app.add_exception_handler(kind, handler)


def route_table(routes: Iterable[Any]) -> Iterator[Any]:
    """Every route, also those of included routers (FastAPI keeps them behind ``original_router``)."""
    for route in routes:
        included = getattr(route, "original_router", None)
        if included is not None:
            yield from route_table(included.routes)
        else:
            yield route


def allowed_methods(routes: Iterable[Any], scope: Scope) -> set[str]:
    """The methods of every route whose path matches the request's."""
    methods: set[str] = set()
    probe = {**scope, "method": "GET"}
    for route in route_table(routes):
        if isinstance(route, Route) and route.methods and route.matches(probe)[0] is not Match.NONE:
            methods |= route.methods
    return methods


class BodySizeLimit:
    """Refuse a request body larger than ``max_bytes`` with 413, before anything reads it."""

    def __init__(self, app: ASGIApp, max_bytes: int, overrides: dict[str, int] | None = None) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.overrides = overrides or {}
        """Other limits for some paths (a model upload is larger than any JSON body)."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.overrides.get(scope.get("path", ""), self.max_bytes)
        declared: int | None = None
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = None
                if declared is not None and declared > limit:
                    await self._refuse(send, limit)
                    return
            elif name == b"transfer-encoding":
                declared = None
                break
        if declared is not None:
            # The server reads exactly Content-Length bytes of body: nothing more to watch.
            await self.app(scope, receive, send)
            return
        received = 0
        started = refused = False

        async def limited_receive() -> Message:
            nonlocal received, refused
            message = await receive()
            if message["type"] == "http.request" and not refused:
                received += len(message.get("body", b""))
                if received > limit:
                    # Answer now and tell the app the client went away: it never sees the body.
                    refused = True
                    if not started:
                        await self._refuse(send, limit)
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if refused:
                return
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        await self.app(scope, limited_receive, guarded_send)

    async def _refuse(self, send: Send, limit: int) -> None:
        # The body is left unread, so the connection ends with the answer: the next request on it
        # would start inside this body (a keep-alive client then got 431 for its next request).
        await send_json(
            send, 413, f"request body too large: at most {limit} bytes", ((b"connection", b"close"),)
        )


async def send_json(
    send: Send, status: int, detail: str, headers: tuple[tuple[bytes, bytes], ...] = ()
) -> None:
    """Answer ``{"detail": ...}`` straight from an ASGI middleware (before the app runs)."""
    body = json.dumps({"detail": detail}).encode()
    head = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()), *headers]
    await send({"type": "http.response.start", "status": status, "headers": head})
    await send({"type": "http.response.body", "body": body})
