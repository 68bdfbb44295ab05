"""The JSON shapes of accounts: who a request acts as, and users as admins see them."""

from __future__ import annotations

from pydantic import BaseModel, Field

from app.domain import Role
from app.web.schemas import Out, UTCTime


class MeOut(BaseModel):
    """Who a request acts as."""

    username: str
    role: Role
    via: str = Field(description="token or cookie")


class UserOut(Out):
    """A user, as admins see it."""

    username: str
    role: Role
    created_at: UTCTime
