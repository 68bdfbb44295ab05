"""The served OpenAPI document (``/openapi.json``), as tools other than FastAPI read it.

Three choices make it read cleanly by validators and client generators (``docs/api.md``,
"Generating a client"; ``tests/web/test_openapi_tools.py``):

- **Operation ids are the route functions' names** (:func:`operation_id`): ``create_session``,
  ``get_proposal``, ``decide``, not FastAPI's ``create_session_api_sessions_post``. A generated
  client's functions are named after them, so each route's function is named as a verb.
- **The event stream is described in OpenAPI 3.1's terms** (:func:`document`). FastAPI describes
  an SSE response with OpenAPI 3.2's ``itemSchema`` inside a document that says ``3.1.0``, which
  a 3.1 validator rejects; here the media type gets a plain ``schema`` (the stream is text) and the
  schema of one event moves to the extension ``x-itemSchema``, where 3.2-aware tools can find it.
- Every request body has a schema and every schema a plain name (no module path): the routes and
  the models declare them (``app.web.api``).
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.routing import APIRoute

EVENT_STREAM = {
    "type": "string",
    "description": (
        "server-sent events (text/event-stream): each event has a name, an id (the session's "
        "event sequence number) and JSON data; `x-itemSchema` describes one event"
    ),
}
"""What a 3.1 tool reads for a ``text/event-stream`` response: text."""


def operation_id(route: APIRoute) -> str:
    """A route's operation id: its function's name (``FastAPI(generate_unique_id_function=...)``).

    The names are unique across the API's modules; FastAPI warns of a repeated one when it builds
    the document, and ``tests/web/test_openapi_tools.py`` checks it.
    """
    return route.name


def in_31_terms(document: dict[str, Any]) -> dict[str, Any]:
    """``document`` with every streamed response (3.2's ``itemSchema``) described as 3.1 has it."""
    for operations in document.get("paths", {}).values():
        for operation in operations.values():
            for response in operation.get("responses", {}).values():
                for media in response.get("content", {}).values():
                    if "itemSchema" in media:
                        media["x-itemSchema"] = media.pop("itemSchema")
                        media["schema"] = dict(EVENT_STREAM)
    return document


def document(app: FastAPI) -> dict[str, Any]:
    """The app's OpenAPI document, built once (FastAPI keeps it) and served at ``/openapi.json``."""
    return in_31_terms(FastAPI.openapi(app))
