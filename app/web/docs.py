"""``/docs``: Swagger UI served from ``static/swagger`` (vendored: the app works on a closed network)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse


def router() -> APIRouter:
    """The API documentation page."""
    r = APIRouter(include_in_schema=False)

    @r.get("/docs", response_class=HTMLResponse)
    async def docs(request: Request) -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=request.app.openapi_url or "/openapi.json",
            title=f"{request.app.title} · API",
            swagger_js_url="/static/swagger/swagger-ui-bundle.js",
            swagger_css_url="/static/swagger/swagger-ui.css",
            swagger_favicon_url="/static/favicon.svg",
        )

    return r
