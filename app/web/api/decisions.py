"""Proposals and decisions: the pending proposal, and the supervisor's answer to it
(``docs/api.md``, "Proposals and decisions").

The decision route is ``async def`` and awaits :func:`run_decision`, which runs the decision on a
live worker; the live page's form post (:mod:`app.web.pages`) awaits the same function, so a key
press and a script's JSON go one way.
"""

from __future__ import annotations

import asyncio

from fastapi import Response

from app.domain import Action, StepInput
from app.live.service import LiveService
from app.live.session import Outcome
from app.web.api.routing import SUPERVISE, json_response, resource_router
from app.web.auth import UserDep
from app.web.blind import BlindDep
from app.web.deps import LiveDep
from app.web.schemas import DecisionIn, DecisionOut, ProposalOut

router = resource_router("decisions")


@router.get("/sessions/{session_id}/proposal", response_model=ProposalOut, dependencies=SUPERVISE)
def get_proposal(session_id: str, live: LiveDep, blind: BlindDep) -> Response:
    """The pending proposal and its deadline; 409 when the session is paused or ended."""
    proposal = live.proposal(session_id)
    live.presence.fetched(session_id, proposal.proposal_id)  # a client is there for it
    out = ProposalOut.model_validate(proposal)
    return json_response(out.blinded() if blind else out)


@router.post("/sessions/{session_id}/decisions", response_model=DecisionOut, dependencies=SUPERVISE)
async def decide(
    session_id: str, body: DecisionIn, user: UserDep, live: LiveDep, blind: BlindDep
) -> Response:
    """Accept (``action`` null or the proposed one) or override the pending proposal."""
    outcome = await run_decision(
        live,
        session_id,
        body.proposal_id,
        body.action,
        decided_by=user.user.username,
        response_time_ms=body.response_time_ms,
        input=StepInput.API,
    )
    if outcome.next_proposal is not None:  # the answer hands the client the next proposal
        live.presence.fetched(session_id, outcome.next_proposal.proposal_id)
    out = DecisionOut.of(outcome)
    return json_response(out.blinded() if blind else out)


async def run_decision(
    live: LiveService,
    session_id: str,
    proposal_id: str,
    action: Action | str | None,
    *,
    decided_by: str,
    input: StepInput,
    response_time_ms: float | None = None,
) -> Outcome:
    """A request's decision, the one way: :meth:`LiveService.decide` on a live worker, awaited.

    The live page's form post and a script's JSON both come here; the event loop waits on
    nothing meanwhile (the decision blocks on the commit's fsync, and that is the worker's)."""
    decided = live.submit(
        live.decide,
        session_id,
        proposal_id,
        action,
        response_time_ms=response_time_ms,
        decided_by=decided_by,
        input=input,
    )
    return await asyncio.wrap_future(decided)
