"""The review's coaching parts: the scorecard fragment, the policy map, the replay (its JSON
scorecard is :mod:`app.web.api.scorecard`).

A review is computed once per ended session and kept (:class:`ReviewCache`): the expert's rerun
of the same child and seed, the learner's final state and the robot's agreement take about a
second for a few hundred steps (``docs/coaching.md``). A session still running is computed
afresh each time. Who may see a session is checked by the routers' dependencies, as for every
other route with a ``session_id`` (:mod:`app.web.auth`).
"""

from __future__ import annotations

import tempfile
import threading
from collections import OrderedDict
from pathlib import Path as FilePath
from typing import Annotated, TypeVar

from fastapi import APIRouter, Depends, Path, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse

from app.domain import Permission, Status
from app.sessions.coaching import SessionReview, review_session
from app.store import Store
from app.web.auth import allow, page_user
from app.web.blind import SIGHTED
from app.web.deps import StoreDep, TemplatesDep
from app.web.review_views import ERROR_WORDS, map_alt, milliseconds, percent, replay_step

T = TypeVar("T")
router = APIRouter(include_in_schema=False, dependencies=[Depends(page_user), allow(Permission.SUPERVISE)])
SessionId = Annotated[str, Path(max_length=64)]


class ReviewCache:
    """Reviews (and map PNGs) of ended sessions, the newest ``size`` kept; one per app."""

    def __init__(self, size: int = 32) -> None:
        self.size = size
        self._lock = threading.Lock()
        self._reviews: OrderedDict[str, SessionReview] = OrderedDict()
        self._maps: OrderedDict[str, bytes] = OrderedDict()
        self._computing: dict[str, threading.Lock] = {}

    def review(self, store: Store, session_id: str) -> SessionReview:
        """The session's review: kept once the session has ended, else computed afresh.

        The page asks for the scorecard and the map at once: the second waits for the first's
        computation (one per session at a time) instead of doing it again.
        """
        with self._lock:
            computing = self._computing.setdefault(session_id, threading.Lock())
        with computing:
            with self._lock:
                if session_id in self._reviews:
                    self._reviews.move_to_end(session_id)
                    return self._reviews[session_id]
            review = review_session(store, session_id)
            if review.info.status is Status.ENDED:
                self._keep(self._reviews, session_id, review)
        with self._lock:
            self._computing.pop(session_id, None)
        return review

    def policy_map(self, store: Store, session_id: str) -> bytes:
        """The PNG of "what you taught the robot" (``app.figures.policy_map``)."""
        with self._lock:
            if session_id in self._maps:
                return self._maps[session_id]
        review = self.review(store, session_id)
        png = _render_map(review)
        if review.info.status is Status.ENDED:
            self._keep(self._maps, session_id, png)
        return png

    def _keep(self, items: OrderedDict[str, T], key: str, value: T) -> None:
        with self._lock:
            items[key] = value
            while len(items) > self.size:
                items.popitem(last=False)


def _render_map(review: SessionReview) -> bytes:
    from app.figures import policy_map  # matplotlib: loaded on the first map only

    with tempfile.TemporaryDirectory() as folder:
        path = policy_map(review.coached, review.info.spec, review.learner, FilePath(folder) / "map.png")
        return path.read_bytes()


def reviews_of(request: Request) -> ReviewCache:
    """The app's review cache (made by ``create_app``)."""
    cache: ReviewCache = request.app.state.reviews
    return cache


ReviewsDep = Annotated[ReviewCache, Depends(reviews_of)]


@router.get("/sessions/{session_id}/scorecard", response_class=HTMLResponse, dependencies=[SIGHTED])
async def scorecard_part(
    request: Request, session_id: SessionId, store: StoreDep, reviews: ReviewsDep, templates: TemplatesDep
) -> Response:
    """The review page's scorecard and map (an htmx fragment)."""
    review = await run_in_threadpool(reviews.review, store, session_id)
    ctx = {
        "sid": session_id,
        "card": review.scorecard,
        "words": ERROR_WORDS,
        "pct": percent,
        "ms": milliseconds,
        "alt": map_alt(review),
    }
    return templates.TemplateResponse(request, "_scorecard.html", ctx)


@router.get("/sessions/{session_id}/map.png", dependencies=[SIGHTED])
async def map_png(session_id: SessionId, store: StoreDep, reviews: ReviewsDep) -> Response:
    """What the trainee taught the robot: the learner's final policy, thresholds, wrong decisions."""
    png = await run_in_threadpool(reviews.policy_map, store, session_id)
    return Response(png, media_type="image/png", headers={"Cache-Control": "private, max-age=60"})


@router.get("/sessions/{session_id}/replay", response_class=HTMLResponse, dependencies=[SIGHTED])
async def replay_part(
    request: Request,
    session_id: SessionId,
    store: StoreDep,
    reviews: ReviewsDep,
    templates: TemplatesDep,
    step: Annotated[int, Query(ge=0, description="the step to show")] = 0,
) -> Response:
    """One step of the replay as it was live (an htmx fragment); a step past the end shows the last."""
    review = await run_in_threadpool(reviews.review, store, session_id)
    if not review.records:
        return HTMLResponse('<p class="empty">This session has no steps to replay.</p>')
    view = replay_step(review, min(step, len(review.records) - 1))
    return templates.TemplateResponse(request, "_replay_step.html", {"replay": view})
