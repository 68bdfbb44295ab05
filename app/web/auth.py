"""Who is asking, and may they: authentication, CSRF and origin checks, roles, ownership — in one place.

Every ``/api`` route has :func:`api_user` as a router-level dependency (pages have
:func:`page_user`), and declares what it needs with :func:`allow`. The checks, in order:

1. **Who.** ``Authorization: Bearer TOKEN`` (a script), else the sign-in cookie (a browser). Neither:
   401 JSON for the API, a redirect to ``/login`` for a page.
2. **CSRF** (cookie-authenticated unsafe requests only; a Bearer header is never sent by a browser
   on its own): a same-origin ``Sec-Fetch-Site``/``Origin`` and the session's CSRF token in the
   ``X-CSRF-Token`` header or the ``csrf_token`` form field. Else 403.
3. **Role**: the route's :class:`~app.domain.Permission` (``allow``). Else 403.
4. **Ownership**, for a route with ``{session_id}``: one's own session; a researcher may read
   (``GET``) anyone's and gets 403 for changing it; anyone else's is 404, exactly as a missing one.
"""

from __future__ import annotations

import hmac
from dataclasses import dataclass
from typing import Annotated, Any
from urllib.parse import quote

from fastapi import Depends, Request
from fastapi.concurrency import run_in_threadpool

from app.domain import GRANTS, Permission
from app.store import SessionNotFound, User
from app.web.deps import Services, services_of

COOKIE = "sparc_session"
CSRF_HEADER = "x-csrf-token"
CSRF_FIELD = "csrf_token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


class NotSignedIn(Exception):
    """No valid credentials: 401 for the API, a redirect to the sign-in page for a page."""

    def __init__(self, detail: str, *, page: str | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        self.page = page
        """For a page: where to come back after signing in."""


class Forbidden(Exception):
    """Signed in, but not allowed: 403 with a sentence that says what is missing."""


@dataclass(frozen=True, slots=True)
class Principal:
    """The person behind a request and how they proved it."""

    user: User
    via: str
    """``"token"`` or ``"cookie"``."""
    csrf_token: str | None = None
    """The browser session's CSRF token (cookie only)."""

    def may(self, permission: Permission) -> bool:
        """True when the user's role grants ``permission``."""
        return permission in GRANTS[self.user.role]


def bearer_token(header: str | None) -> str | None:
    """The token of an ``Authorization`` header: ``None`` without one, ``""`` for another scheme."""
    if header is None:
        return None
    scheme, _, token = header.partition(" ")
    return token.strip() if scheme.lower() == "bearer" else ""


def _bearer(request: Request) -> str | None:
    return bearer_token(request.headers.get("authorization"))


def identify(services: Services, request: Request) -> Principal | None:
    """The principal of the request's credentials, or ``None`` (blocking: one indexed read)."""
    token = _bearer(request)
    if token is not None:
        user = services.accounts.user_for_token(token)
        if user is None:
            return None
        services.tokens.put(token, user)  # believed a short while without the read (principals.py)
        return Principal(user, "token")
    session = services.accounts.web_session(request.cookies.get(COOKIE))
    return None if session is None else Principal(session.user, "cookie", session.csrf_token)


def for_observers(route: Any) -> Any:
    """Mark a route that a session's observers may call too (the observer page, its stream, an
    observation, the emergency stop): they were given the session (``docs/robots.md``)."""
    route.observers = True
    return route


def _observer_route(request: Request) -> bool:
    return bool(getattr(request.scope.get("endpoint"), "observers", False))


def check_ownership(
    services: Services, principal: Principal, session_id: str, method: str, *, observers: bool = False
) -> None:
    """Raise unless the principal may touch the session this way (404 hides others' sessions);
    ``observers``: the route is one its observers may call, and they may."""
    owner = services.live.owner(session_id)  # raises SessionNotFound for a missing one
    given = observers and owner != principal.user.username and principal.may(Permission.OBSERVE)
    if given and principal.user.username in services.live.observers(session_id):
        return
    _may_touch(principal, owner, session_id, method)


def _may_touch(principal: Principal, owner: str | None, session_id: str, method: str) -> None:
    if owner == principal.user.username:
        return
    if principal.may(Permission.READ_ALL):
        if method in SAFE_METHODS:
            return
        raise Forbidden("this session is someone else's: researchers may read it, not change it")
    raise SessionNotFound(session_id)


def _who(services: Services, request: Request) -> Principal | None:
    principal = identify(services, request)
    session_id = request.path_params.get("session_id")
    if principal is not None and session_id is not None:
        observers = _observer_route(request)
        check_ownership(services, principal, str(session_id), request.method, observers=observers)
    return principal


def kept_principal(services: Services, token: str | None) -> Principal | None:
    """The principal of a token checked lately (:mod:`app.web.principals`), or ``None``."""
    user = services.tokens.get(token) if token else None
    return None if user is None else Principal(user, "token")


def touch_in_memory(services: Services, principal: Principal, session_id: str, method: str) -> bool:
    """Check ownership from the session in memory (raising as :func:`check_ownership`); ``False``
    when it is not in memory (its owner is in the database)."""
    live = services.live.registry.get(session_id)
    if live is None:
        return False
    _may_touch(principal, live.owner, session_id, method)
    return True


def _quick(services: Services, request: Request) -> Principal | None:
    """The principal without blocking, or ``None`` when it takes the database: a token checked
    lately for a session in memory (or a route without one)."""
    principal = kept_principal(services, _bearer(request))
    if principal is None:
        return None
    session_id = request.path_params.get("session_id")
    if session_id is None:
        return principal
    if _observer_route(request) or not touch_in_memory(services, principal, str(session_id), request.method):
        return None
    return principal


def same_origin(request: Request) -> bool:
    """False when the browser says the request comes from another site (``Sec-Fetch-Site``, ``Origin``)."""
    site = request.headers.get("sec-fetch-site")
    if site is not None and site not in ("same-origin", "none"):
        return False
    origin = request.headers.get("origin")
    if origin is not None:
        host = request.headers.get("host", "")
        return origin in (f"{request.url.scheme}://{host}", f"http://{host}", f"https://{host}")
    return True


async def check_csrf(request: Request, principal: Principal) -> None:
    """Raise :class:`Forbidden` for a cookie-authenticated unsafe request without a valid CSRF token."""
    if principal.via != "cookie" or request.method in SAFE_METHODS:
        return
    if not same_origin(request):
        raise Forbidden("cross-site request refused: this action must come from a SPARC Studio page")
    sent = request.headers.get(CSRF_HEADER)
    if sent is None and request.headers.get("content-type", "").startswith(
        ("application/x-www-form-urlencoded", "multipart/form-data")
    ):
        value = (await request.form()).get(CSRF_FIELD)
        sent = value if isinstance(value, str) else None
    expected = principal.csrf_token or ""
    if not sent or not hmac.compare_digest(sent.encode(), expected.encode()):
        raise Forbidden("missing or wrong CSRF token: reload the page and try again")


async def _principal(request: Request) -> Principal | None:
    services = services_of(request)
    # A script's kept token for a session in memory is checked here; else one hop to a thread.
    principal = _quick(services, request) or await run_in_threadpool(_who, services, request)
    if principal is not None:
        await check_csrf(request, principal)
        request.state.principal = principal
    return principal


async def api_user(request: Request) -> Principal:
    """The API's router-level check: a principal, or 401."""
    principal = await _principal(request)
    if principal is None:
        raise NotSignedIn(
            "not signed in: send Authorization: Bearer TOKEN (`sparc tokens create`) or sign in"
        )
    return principal


async def page_user(request: Request) -> Principal:
    """The pages' router-level check: a principal, or a redirect to the sign-in page."""
    principal = await _principal(request)
    if principal is None:
        back = request.url.path + (f"?{request.url.query}" if request.url.query else "")
        raise NotSignedIn("sign in to see this page", page=quote(back, safe="/?=&"))
    return principal


def current(request: Request) -> Principal:
    """The principal the router-level check found (routes take it as :data:`UserDep`)."""
    principal: Principal | None = getattr(request.state, "principal", None)
    if principal is None:  # a route outside the checked routers asked for a user
        raise NotSignedIn("not signed in")
    return principal


def require(principal: Principal, permission: Permission) -> None:
    """Raise :class:`Forbidden` unless the principal's role grants ``permission``."""
    if not principal.may(permission):
        raise Forbidden(f"your role may not do this (it needs the {permission} permission)")


def allow(permission: Permission) -> Any:
    """A route's declared need: ``dependencies=[allow(Permission.SUPERVISE)]`` (403 without it)."""

    async def check(request: Request) -> None:
        require(current(request), permission)

    check.permission = permission  # type: ignore[attr-defined]  # read by the route-table test
    return Depends(check)


async def _current(request: Request) -> Principal:
    return current(request)


UserDep = Annotated[Principal, Depends(_current)]
