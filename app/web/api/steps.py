"""The step log: every executed step of a session, and taking back what the learner learnt from
one (``docs/api.md``, "The step log").
"""

from __future__ import annotations

from typing import Literal

from fastapi import Path, Query, Response

from app.sessions.export import export_bytes
from app.web.api.routing import SUPERVISE, json_response, resource_router
from app.web.blind import SIGHTED
from app.web.deps import LiveDep, StoreDep
from app.web.schemas import ExclusionIn, ExclusionOut, StepOut

ExportFormat = Literal["json", "csv", "jsonl", "parquet"]
EXPORTS: dict[str, object] = {
    "text/csv": {},
    "application/x-ndjson": {},
    "application/vnd.apache.parquet": {},
}
"""The step log's other media types (storage's export columns)."""

router = resource_router("steps")


@router.get(
    "/sessions/{session_id}/steps",
    response_model=list[StepOut],
    responses={200: {"content": EXPORTS}},
    dependencies=[*SUPERVISE, SIGHTED],
)
def list_steps(
    session_id: str,
    live: LiveDep,
    store: StoreDep,
    format: ExportFormat = Query("json", description="json (this schema) or storage's export columns"),
) -> list[StepOut] | Response:
    """Every executed step: ``json`` as below, ``csv``/``jsonl``/``parquet`` with storage's columns."""
    if format == "json":
        return [StepOut.model_validate(r) for r in live.history(session_id)]
    data, media_type = export_bytes(store, [session_id], format)
    headers = {"Content-Disposition": f'attachment; filename="session-{session_id}.{format}"'}
    return Response(content=data, media_type=media_type, headers=headers)


@router.post(
    "/sessions/{session_id}/steps/{step}/exclude", response_model=ExclusionOut, dependencies=SUPERVISE
)
def exclude_step(
    session_id: str,
    body: ExclusionIn,
    live: LiveDep,
    step: int = Path(ge=0, le=2**31 - 1, description="a step that has run"),
) -> Response:
    """Take back what the learner learnt from a step (the action ran: that stays); idempotent.

    404 for a step the session never reached, 409 for the pending one (it has not run yet).
    """
    return json_response(ExclusionOut.of(live.exclude(session_id, step, body.reason)))
