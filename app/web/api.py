"""The JSON API: sessions, proposals, decisions, pause/resume/end, the step log."""

from __future__ import annotations

import secrets
from datetime import UTC, datetime
from typing import Literal

from fastapi import APIRouter, Query, Response, status
from pydantic import BaseModel

from app.store import SessionSpec
from app.web.deps import ManagerDep, SettingsDep, StoreDep
from app.web.schemas import (
    DecisionIn,
    DecisionOut,
    ErrorOut,
    ProposalOut,
    SessionCreate,
    SessionOut,
    StepOut,
    decision_out,
    proposal_out,
    session_out,
    step_out,
)

_EXPORT_TYPES = ("text/csv", "application/x-ndjson", "application/vnd.apache.parquet")
ExportFormat = Literal["json", "csv", "jsonl", "parquet"]

_ERRORS: dict[int | str, dict[str, object]] = {
    404: {"model": ErrorOut, "description": "no such session"},
    409: {"model": ErrorOut, "description": "the request conflicts with the session's state"},
    413: {"model": ErrorOut, "description": "request body too large"},
    422: {"model": ErrorOut, "description": "malformed body or value out of range"},
}


def json_response(body: BaseModel, status_code: int = 200) -> Response:
    """A response model as JSON, serialised once by pydantic.

    Returned as a ``Response``, FastAPI neither validates it again (the model was validated when
    it was built) nor makes a second thread hop to do so; ``response_model`` still documents it.
    """
    return Response(body.model_dump_json(), status_code=status_code, media_type="application/json")


def spec_from(body: SessionCreate, *, default_countdown_s: float | None) -> SessionSpec:
    """The storage spec of a new session (omitted countdown: the server's default)."""
    seed = body.seed if body.seed is not None else secrets.randbelow(2**31)
    profile: str
    if isinstance(body.child, str):
        profile, motivation, engagement = body.child, None, None
    else:
        profile = "custom"
        motivation = body.child.motivation_threshold
        engagement = body.child.engagement_threshold
    countdown = body.countdown_s if "countdown_s" in body.model_fields_set else default_countdown_s
    name = body.name or f"{profile} child, {datetime.now(UTC):%Y-%m-%d %H:%M}"
    return SessionSpec(
        name=name.strip() or "session",
        profile=profile,
        motivation_threshold=motivation,
        engagement_threshold=engagement,
        learner=body.learner,
        seed=seed,
        countdown_s=countdown,
        supervisor_kind=body.supervisor_kind,
        pretrained=body.pretrained,
    )


def router() -> APIRouter:
    """The ``/api`` routes. Handlers are ``def``: FastAPI runs them in worker threads."""
    r = APIRouter(prefix="/api", tags=["api"], responses=_ERRORS)

    @r.post("/sessions", status_code=status.HTTP_201_CREATED, response_model=SessionOut)
    def create_session(body: SessionCreate, manager: ManagerDep, settings: SettingsDep) -> Response:
        """Create a session and make its first proposal (its countdown starts now)."""
        info = manager.create(spec_from(body, default_countdown_s=settings.countdown_s))
        return json_response(session_out(info), status.HTTP_201_CREATED)

    @r.get("/sessions", response_model=list[SessionOut])
    def list_sessions(manager: ManagerDep) -> list[SessionOut]:
        """Every session, oldest first."""
        return [session_out(info) for info in manager.list_sessions()]

    @r.get("/sessions/{session_id}", response_model=SessionOut)
    def get_session(session_id: str, manager: ManagerDep) -> Response:
        """One session."""
        return json_response(session_out(manager.get(session_id)))

    @r.get("/sessions/{session_id}/proposal", response_model=ProposalOut)
    def get_proposal(session_id: str, manager: ManagerDep) -> Response:
        """The pending proposal and its deadline; 409 when the session is paused or ended."""
        return json_response(proposal_out(manager.proposal(session_id)))

    @r.post("/sessions/{session_id}/decisions", response_model=DecisionOut)
    def decide(session_id: str, body: DecisionIn, manager: ManagerDep) -> Response:
        """Accept (``action`` null or the proposed one) or override the pending proposal."""
        outcome = manager.decide(
            session_id, body.proposal_id, body.action, response_time_ms=body.response_time_ms
        )
        return json_response(decision_out(outcome))

    @r.post("/sessions/{session_id}/pause", response_model=SessionOut)
    def pause(session_id: str, manager: ManagerDep) -> Response:
        """Stop the countdown; the proposal waits."""
        return json_response(session_out(manager.pause(session_id)))

    @r.post("/sessions/{session_id}/resume", response_model=SessionOut)
    def resume(session_id: str, manager: ManagerDep) -> Response:
        """Restart the countdown with a fresh deadline."""
        return json_response(session_out(manager.resume(session_id)))

    @r.post("/sessions/{session_id}/end", response_model=SessionOut)
    def end(session_id: str, manager: ManagerDep) -> Response:
        """End the session for good."""
        return json_response(session_out(manager.end(session_id)))

    @r.get(
        "/sessions/{session_id}/steps",
        response_model=list[StepOut],
        responses={
            200: {
                "content": {"text/csv": {}, "application/x-ndjson": {}, "application/vnd.apache.parquet": {}}
            }
        },
    )
    def steps(
        session_id: str,
        manager: ManagerDep,
        store: StoreDep,
        format: ExportFormat = Query("json", description="json (this schema) or storage's export columns"),
    ) -> list[StepOut] | Response:
        """Every executed step: ``json`` as below, ``csv``/``jsonl``/``parquet`` with storage's columns."""
        if format == "json":
            return [step_out(s) for s in manager.history(session_id)]
        from app.store.export import export_bytes

        data, media_type = export_bytes(store, [session_id], format)
        ext = {"csv": "csv", "jsonl": "jsonl", "parquet": "parquet"}[format]
        headers = {"Content-Disposition": f'attachment; filename="session-{session_id}.{ext}"'}
        return Response(content=data, media_type=media_type, headers=headers)

    return r
