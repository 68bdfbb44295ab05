"""Signing in and out: ``/login``, ``POST /logout``, the first run's one-time link, the password page.

The sign-in cookie is the only credential a browser holds: ``HttpOnly`` (scripts cannot read it),
``SameSite=Lax`` (other sites' forms and scripts do not carry it), ``Secure`` over HTTPS; the
server keeps only its SHA-256, with an expiry, so signing out or an expiry ends it for good.

A password is checked on the accounts' own password workers (``app/accounts/work.py``): the
routes await it without holding a thread, so a flood of sign-ins never stalls anyone else.
"""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, Depends, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates

from app.accounts import AccountService, BadCredentials, SignIn, Throttled
from app.config import Settings
from app.domain import GRANTS, Permission
from app.store import AccountError
from app.web.auth import COOKIE, Forbidden, Principal, UserDep, allow, page_user, same_origin
from app.web.deps import AccountsDep, SettingsDep, TemplatesDep

#: Public: the sign-in page and the first run's link.
router = APIRouter(include_in_schema=False)
#: One's own account: signed in (and CSRF-checked) by the router.
account = APIRouter(include_in_schema=False, dependencies=[Depends(page_user), allow(Permission.OWN_ACCOUNT)])


def safe_next(value: object) -> str:
    """Where to go after signing in: a path on this site only (never ``//other.example``)."""
    if isinstance(value, str) and value.startswith("/") and not value.startswith(("//", "/\\")):
        return value[:500]
    return "/"


async def form_fields(request: Request) -> dict[str, str]:
    """A posted form's text fields (files are left out)."""
    raw = await request.form()
    return {k: v for k, v in raw.items() if isinstance(v, str)}


def client_address(request: Request) -> str:
    """The address the sign-in limits count: the peer's, or a trusted proxy's ``X-Forwarded-For``
    (uvicorn puts it in the scope only for ``SPARC_TRUSTED_PROXIES``)."""
    return request.client.host if request.client else "unknown"


def _throttled(response: Response, exc: Throttled) -> Response:
    response.headers["Retry-After"] = str(exc.retry_after_s)
    return response


def signed_in(request: Request, settings: Settings, signed: SignIn, to: str) -> Response:
    """Go to ``to`` with the new sign-in's cookie set (an observer's home is the sessions they
    were given: the studio's home is not theirs)."""
    if to == "/" and Permission.SUPERVISE not in GRANTS[signed.session.user.role]:
        to = "/observe"
    response = RedirectResponse(to, status_code=status.HTTP_303_SEE_OTHER)
    secure = settings.secure_cookies if settings.secure_cookies is not None else request.url.scheme == "https"
    response.set_cookie(
        COOKIE,
        signed.cookie,
        max_age=int(settings.session_ttl_s),
        httponly=True,
        samesite="lax",
        secure=secure,
        path="/",
    )
    return response


@router.get("/login", response_class=HTMLResponse)
def login_page(request: Request, templates: TemplatesDep, next: str = "/") -> Response:
    ctx = {"next": safe_next(next), "username": "", "error": None}
    return templates.TemplateResponse(request, "login.html", ctx)


@router.post("/login", response_class=HTMLResponse)
async def login(
    request: Request, accounts: AccountsDep, settings: SettingsDep, templates: TemplatesDep
) -> Response:
    form = await form_fields(request)
    to = safe_next(form.get("next"))
    if not same_origin(request):  # login CSRF: another site signing a browser in as someone else
        raise Forbidden("cross-site sign-in refused")
    username, password = form.get("username", ""), form.get("password", "")
    try:
        begun = accounts.begin_sign_in(username, password, client=client_address(request))
        signed = await asyncio.wrap_future(begun)
    except Throttled as exc:
        ctx = {"next": to, "username": username[:64], "error": str(exc)}
        return _throttled(templates.TemplateResponse(request, "login.html", ctx, status_code=429), exc)
    except BadCredentials as exc:
        ctx = {"next": to, "username": username[:64], "error": str(exc)}
        return templates.TemplateResponse(request, "login.html", ctx, status_code=401)
    return signed_in(request, settings, signed, to)


@account.post("/logout")
async def logout(request: Request, accounts: AccountsDep) -> Response:
    await run_in_threadpool(accounts.sign_out, request.cookies.get(COOKIE))
    response = RedirectResponse("/login", status_code=status.HTTP_303_SEE_OTHER)
    response.delete_cookie(COOKIE, path="/")
    return response


@router.get("/login/once")
def sign_in_once(
    request: Request, accounts: AccountsDep, settings: SettingsDep, templates: TemplatesDep, token: str = ""
) -> Response:
    """The first run's link: signs in once, then asks for a password."""
    signed = accounts.use_link(token)
    if signed is None:
        detail = "this sign-in link was used already or has expired: restart the server for a new one"
        ctx = {"title": "Link not valid", "detail": detail, "back": None}
        return templates.TemplateResponse(request, "message.html", ctx, status_code=404)
    return signed_in(request, settings, signed, "/account/password?first=1")


def _password_page(
    request: Request,
    templates: Jinja2Templates,
    principal: Principal,
    *,
    first: bool = False,
    error: str | None = None,
) -> Response:
    ctx = {
        "username": principal.user.username,
        "first_run": first,
        "has_password": principal.user.password_hash is not None,
        "error": error,
    }
    return templates.TemplateResponse(
        request, "password.html", ctx, status_code=200 if error is None else 422
    )


@account.get("/account/password", response_class=HTMLResponse)
def password_page(request: Request, principal: UserDep, templates: TemplatesDep, first: str = "") -> Response:
    return _password_page(request, templates, principal, first=bool(first))


@account.post("/account/password", response_class=HTMLResponse)
async def set_password(
    request: Request,
    principal: UserDep,
    accounts: AccountsDep,
    settings: SettingsDep,
    templates: TemplatesDep,
) -> Response:
    """Change one's own password: from a signed-in browser, with the current one (a token cannot)."""
    if principal.via != "cookie":
        raise Forbidden(
            "a password is changed from a signed-in browser, with the current one, not with a token; "
            "an admin sets one with `sparc users password NAME --password-stdin`"
        )
    form = await form_fields(request)
    password = form.get("password", "")
    if password != form.get("again", ""):
        return _password_page(request, templates, principal, error="the two passwords differ")
    try:
        signed = await _change(accounts, principal.user.username, form, password, client_address(request))
    except Throttled as exc:
        return _throttled(_password_page(request, templates, principal, error=str(exc)), exc)
    except AccountError as exc:
        return _password_page(request, templates, principal, error=str(exc))
    # Every other browser of the user is signed out; this one goes on with a new session.
    return signed_in(request, settings, signed, "/")


async def _change(
    accounts: AccountService, username: str, form: dict[str, str], new: str, client: str
) -> SignIn:
    begun = accounts.begin_password_change(username, form.get("current") or None, new, client=client)
    return await asyncio.wrap_future(begun)
