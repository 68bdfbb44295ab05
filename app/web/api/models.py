"""Pretrained models: the names a new session may start from, and adding one
(``docs/api.md``, "Pretrained models").
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request, Response, status
from fastapi.concurrency import run_in_threadpool

from app.domain import Permission
from app.live.errors import InvalidRequest
from app.web.api.routing import SUPERVISE, json_response, resource_router
from app.web.auth import allow
from app.web.deps import LiveDep
from app.web.schemas import ModelsOut, model_name

router = resource_router("models")

MODEL_FILE = {
    "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}},
    "required": True,
}
"""The upload's body in the OpenAPI document: the file's bytes, as they are (the route reads them)."""


@router.get("/models", response_model=ModelsOut, dependencies=SUPERVISE)
def list_models(live: LiveDep) -> Response:
    """The pretrained models a session may start from (``pretrained``: one of these names)."""
    return json_response(ModelsOut(models=live.shelf.names() if live.shelf else []))


@router.post(
    "/models",
    status_code=status.HTTP_201_CREATED,
    response_model=ModelsOut,
    dependencies=[allow(Permission.UPLOAD_MODELS)],
    openapi_extra={"requestBody": MODEL_FILE},
)
async def upload_model(
    request: Request, live: LiveDep, name: Annotated[str, Depends(model_name)]
) -> Response:
    """Add a model file (``sparc retrain``'s output) under ``name``; it is checked before it is kept."""
    if live.shelf is None:
        raise InvalidRequest("this server has no models folder (SPARC_MODELS_DIR)")
    data = await request.body()
    await run_in_threadpool(live.shelf.save, name, data)
    return json_response(ModelsOut(models=live.shelf.names()), status.HTTP_201_CREATED)
