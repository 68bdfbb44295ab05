"""What every JSON resource shares: its router, the errors it documents, its answer serialised once.

Each resource of the API (:mod:`app.web.api`) has a router made by :func:`resource_router`: under
``/api``, tagged with the resource's name, documenting the error answers of :data:`ERRORS`, and
with the one check of who is asking (:func:`app.web.auth.api_user`) as its dependency; each route
then declares the permission it needs (``dependencies=SUPERVISE``, or ``allow(...)``).
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, Response
from pydantic import BaseModel

from app.domain import Permission
from app.web.auth import allow, api_user
from app.web.schemas import ErrorOut

ERRORS: dict[int | str, dict[str, object]] = {
    400: {"model": ErrorOut, "description": "a body that is not UTF-8 JSON, or an unknown host"},
    401: {"model": ErrorOut, "description": "no valid token or sign-in"},
    403: {"model": ErrorOut, "description": "the role may not do this, or a cross-site request"},
    404: {"model": ErrorOut, "description": "no such session (or another person's)"},
    409: {"model": ErrorOut, "description": "the request conflicts with the session's state"},
    413: {"model": ErrorOut, "description": "request body too large"},
    422: {"model": ErrorOut, "description": "malformed body or value out of range"},
    429: {"model": ErrorOut, "description": "too many running sessions"},
    503: {"model": ErrorOut, "description": "the database could not take the request: nothing changed"},
}
"""The error answers every JSON route may give (``{"detail": ...}``, :mod:`app.web.errors`)."""

SUPERVISE = [allow(Permission.SUPERVISE)]
"""The permission of the routes that create, supervise and read one's own sessions."""


def resource_router(tag: str, responses: dict[int | str, dict[str, object]] | None = None) -> APIRouter:
    """The router of one resource: under ``/api``, tagged ``tag``, signed in (a token or a cookie)."""
    return APIRouter(
        prefix="/api", tags=[tag], responses={**ERRORS, **(responses or {})}, dependencies=[Depends(api_user)]
    )


def json_response(body: BaseModel, status_code: int = 200, headers: dict[str, str] | None = None) -> Response:
    """A response model as JSON, serialised once by pydantic.

    Returned as a ``Response``, FastAPI neither validates it again (the model was validated when
    it was built) nor makes a second thread hop to do so; ``response_model`` still documents it.
    """
    return Response(
        body.model_dump_json(), status_code=status_code, media_type="application/json", headers=headers
    )
