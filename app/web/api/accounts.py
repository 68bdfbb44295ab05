"""Accounts: who a token or a sign-in acts as, and the users (``docs/api.md``, "Authentication").

Users and tokens are made with the CLI (``sparc users``, ``sparc tokens``), not over the API.
"""

from __future__ import annotations

from fastapi import Response

from app.domain import Permission
from app.web.account_schemas import MeOut, UserOut
from app.web.api.routing import json_response, resource_router
from app.web.auth import UserDep, allow
from app.web.deps import AccountsDep

router = resource_router("accounts")


@router.get("/me", response_model=MeOut, dependencies=[allow(Permission.OWN_ACCOUNT)])
def get_me(user: UserDep) -> Response:
    """Who the token (or the sign-in) acts as."""
    return json_response(MeOut(username=user.user.username, role=user.user.role, via=user.via))


@router.get("/users", response_model=list[UserOut], dependencies=[allow(Permission.MANAGE_USERS)])
def list_users(accounts: AccountsDep) -> list[UserOut]:
    """Every user (admins only; `sparc users` adds and removes them)."""
    return [UserOut.model_validate(u) for u in accounts.accounts.users()]
