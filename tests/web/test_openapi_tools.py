"""The served OpenAPI document, read by tools no one here wrote.

``openapi-spec-validator`` accepts it; ``openapi-python-client`` generates a client from it with no
warning, and that client, imported from ``tmp_path``, drives a session on a real server; every raw
request and response of that drive is valid by ``openapi-core`` against the same document.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import httpx
import pytest
from openapi_core import OpenAPI
from openapi_core.testing import MockRequest, MockResponse
from openapi_core.validation.response.exceptions import InvalidData
from openapi_spec_validator import validate
from openapi_spec_validator.validation.exceptions import OpenAPIValidationError

from app.domain import ACTION_NAMES
from app.server import ServerThread
from app.web import events
from app.web.api import ROUTERS
from app.web.openapi import in_31_terms
from tests.web.conftest import TestClient

CLIENT = "sparc_studio_client"
"""The generated package's name (in ``tmp_path``)."""


def operations(doc: dict[str, Any]) -> Iterator[tuple[str, str, dict[str, Any]]]:
    for path, methods in doc["paths"].items():
        for method, operation in methods.items():
            yield path, method, operation


def test_the_served_document_is_valid_openapi_31(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    assert doc["openapi"].startswith("3.1.")
    validate(doc)  # raises on any error
    stream = doc["paths"]["/api/sessions/{session_id}/events"]["get"]["responses"]["200"]
    media = stream["content"]["text/event-stream"]
    assert media["schema"]["type"] == "string" and "itemSchema" not in media
    assert set(media["x-itemSchema"]["properties"]) >= {"event", "data", "id"}


def test_fastapis_own_document_is_what_the_validator_refused() -> None:
    # What FastAPI writes for an event stream (OpenAPI 3.2's itemSchema in a 3.1.0 document).
    item = {"type": "object", "properties": {"data": {"type": "string"}}}
    doc = {
        "openapi": "3.1.0",
        "info": {"title": "t", "version": "1"},
        "paths": {
            "/events": {
                "get": {
                    "responses": {
                        "200": {"description": "ok", "content": {"text/event-stream": {"itemSchema": item}}}
                    }
                }
            }
        },
    }
    with pytest.raises(OpenAPIValidationError):
        validate(json.loads(json.dumps(doc)))
    validate(in_31_terms(doc))


def test_operation_ids_are_the_route_functions_names_and_unique(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    ids = [op["operationId"] for _p, _m, op in operations(doc)]
    assert len(ids) == len(set(ids))
    assert {
        "create_session",
        "list_sessions",
        "get_proposal",
        "decide",
        "pause_session",
        "list_steps",
    } <= set(ids)
    assert not [i for i in ids if "_api_" in i or i.endswith(("_get", "_post"))]
    functions = {route.endpoint.__name__ for r in (*ROUTERS, events.router) for route in r.routes}  # type: ignore[attr-defined]
    assert set(ids) == functions


def test_every_schema_has_a_plain_name_and_every_body_a_schema(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    assert not [name for name in doc["components"]["schemas"] if "__" in name or "." in name]
    for path, method, op in operations(doc):
        for media_type, media in op.get("requestBody", {}).get("content", {}).items():
            assert "schema" in media, f"{method.upper()} {path} {media_type} has no schema"
    upload = doc["paths"]["/api/models"]["post"]["requestBody"]["content"]["application/octet-stream"]
    assert upload["schema"] == {"type": "string", "format": "binary"}


# -- a generated client drives a session ------------------------------------------------------


@dataclass
class Exchange:
    """One request the generated client sent and the raw response it got."""

    request: MockRequest
    response: MockResponse


def recorded(exchanges: list[Exchange]) -> Any:
    """An httpx response hook that keeps each request and raw response as openapi-core reads them."""

    def hook(response: httpx.Response) -> None:
        response.read()
        request = response.request
        exchanges.append(
            Exchange(
                MockRequest(
                    f"{request.url.scheme}://{request.url.netloc.decode()}",
                    request.method,
                    request.url.path,
                    args=dict(request.url.params),
                    headers=dict(request.headers),
                    data=request.content,
                    content_type=request.headers.get("content-type", ""),
                ),
                MockResponse(
                    response.content,
                    response.status_code,
                    headers=dict(response.headers),
                    content_type=response.headers.get("content-type", ""),
                ),
            )
        )

    return hook


def generate(doc: dict[str, Any], where: Path) -> str:
    """``openapi-python-client generate`` on ``doc`` into ``where/CLIENT``; returns what it printed."""
    path = where / "openapi.json"
    path.write_text(json.dumps(doc))
    tools = Path(sys.executable).parent  # openapi-python-client, and the ruff it formats with
    done = subprocess.run(
        [
            str(tools / "openapi-python-client"),
            "generate",
            "--path",
            str(path),
            "--output-path",
            str(where / CLIENT),
            "--meta",
            "none",
            "--fail-on-warning",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PATH": f"{tools}{os.pathsep}{os.environ.get('PATH', '')}"},
    )
    printed = done.stdout + done.stderr
    assert done.returncode == 0, printed
    return printed


@pytest.fixture
def generated(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    """An importer of the generated client's modules (``"api.sessions.create_session"``, ``"models"``)."""
    monkeypatch.syspath_prepend(str(tmp_path))

    def module(name: str) -> ModuleType:
        return importlib.import_module(f"{CLIENT}.{name}")

    yield module
    for name in [m for m in sys.modules if m == CLIENT or m.startswith(f"{CLIENT}.")]:
        del sys.modules[name]


def test_a_generated_client_drives_a_session_and_every_response_is_valid(
    live_server: ServerThread, tmp_path: Path, generated: Any
) -> None:
    doc = httpx.get(f"{live_server.url}/openapi.json").json()
    printed = generate(doc, tmp_path)
    assert "warning" not in printed.lower(), printed
    models = generated("models")
    get_me, list_steps = generated("api.accounts.get_me"), generated("api.steps.list_steps")
    create, end = generated("api.sessions.create_session"), generated("api.sessions.end_session")
    get_proposal, decide = generated("api.decisions.get_proposal"), generated("api.decisions.decide")

    exchanges: list[Exchange] = []
    api = generated("client").AuthenticatedClient(
        base_url=live_server.url,
        token=live_server.token,  # type: ignore[attr-defined]
        raise_on_unexpected_status=True,
        httpx_args={"event_hooks": {"response": [recorded(exchanges)]}},
    )
    with api:
        assert get_me.sync(client=api).username == "tester"
        body = models.SessionCreate.from_dict(
            {"name": "generated client", "child": "high", "learner": "random", "seed": 7, "countdown_s": None}
        )
        session = create.sync(client=api, body=body)
        assert isinstance(session, models.SessionOut), session
        assert session.status.value == "running" and session.step == 0
        for override in (False, True, False):
            proposal = get_proposal.sync(session.id, client=api)
            assert isinstance(proposal, models.ProposalOut), proposal
            other = next(a for a in ACTION_NAMES if a != proposal.action.value)
            action = other if override else None
            decision = models.DecisionIn.from_dict({"proposal_id": proposal.proposal_id, "action": action})
            outcome = decide.sync(session.id, client=api, body=decision)
            assert isinstance(outcome, models.DecisionOut), outcome
            assert outcome.step == proposal.step
        log = list_steps.sync(session.id, client=api)
        assert [s.step for s in log] == [0, 1, 2]
        assert [s.decision.value for s in log] == ["accepted", "overridden", "accepted"]
        ended = end.sync(session.id, client=api)
        assert isinstance(ended, models.SessionOut) and ended.status.value == "ended"

    assert [(e.request.method, e.response.status_code) for e in exchanges] == [
        ("get", 200),
        ("post", 201),
        *[("get", 200), ("post", 200)] * 3,
        ("get", 200),
        ("post", 200),
    ]
    spec = OpenAPI.from_dict(doc)
    for exchange in exchanges:
        spec.validate_request(exchange.request)
        spec.validate_response(exchange.request, exchange.response)
    # The validation is not vacuous: a session without its status is refused.
    created = exchanges[1]
    broken = {k: v for k, v in json.loads(created.response.data).items() if k != "status"}
    with pytest.raises(InvalidData):
        spec.validate_response(created.request, MockResponse(json.dumps(broken).encode(), 201))
