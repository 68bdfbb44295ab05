"""A session's scorecard: the supervisor's decisions against the expert's (``docs/coaching.md``).

The review page shows the same scorecard as a fragment (:mod:`app.web.review`); both read it off
the app's review cache, computed once per ended session.
"""

from __future__ import annotations

from fastapi import Response

from app.web.api.routing import SUPERVISE, json_response, resource_router
from app.web.blind import SIGHTED
from app.web.coaching_schemas import ScorecardOut
from app.web.deps import StoreDep
from app.web.review import ReviewsDep, SessionId

router = resource_router("coaching")


@router.get(
    "/sessions/{session_id}/scorecard", response_model=ScorecardOut, dependencies=[*SUPERVISE, SIGHTED]
)
def get_scorecard(session_id: SessionId, store: StoreDep, reviews: ReviewsDep) -> Response:
    """The session against the expert (the simulated child's own rule): agreement, errors by
    kind with their steps, response times, final performance against the expert's run of the
    same child and seed, and the robot's end-of-session agreement."""
    card = reviews.review(store, session_id).scorecard
    return json_response(ScorecardOut.of(session_id, card))
