"""A real session's world (``docs/robots.md``): the child's observations, the robot's answer, the
emergency stop, and who may code the child.

Observers (people the owner gave the session to, any role with the ``observe`` permission) may
post observations and press the emergency stop (:func:`~app.web.auth.for_observers`); the rest is
the owner's. Each route calls one :class:`~app.live.service.LiveService` method on a live worker.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any, TypeVar

from fastapi import Response

from app.domain import ObservedBy, Permission
from app.live.service import LiveService
from app.web.api.routing import SUPERVISE, json_response, resource_router
from app.web.auth import UserDep, allow, for_observers
from app.web.blind import BlindDep
from app.web.deps import LiveDep
from app.web.schemas import SessionOut
from app.web.world_schemas import (
    ObservationIn,
    ObservationOut,
    ObserversIn,
    PerformingOut,
    RobotAnswerIn,
    WorldOut,
)

router = resource_router("world")
OBSERVE = [allow(Permission.OBSERVE)]
T = TypeVar("T")


async def on_worker(live: LiveService, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """Run a live call on a live worker (where decisions run), awaited."""
    return await asyncio.wrap_future(live.submit(fn, *args, **kwargs))


@router.post(
    "/sessions/{session_id}/observations",
    response_model=ObservationOut,
    status_code=201,
    dependencies=OBSERVE,
)
@for_observers
async def add_observation(session_id: str, body: ObservationIn, user: UserDep, live: LiveDep) -> Response:
    """Keep an observation of an observed child (each value in [0, 1]); 409 for a simulated child
    or an ended session. The next proposal is made on the latest."""
    state = (body.performance, body.engagement, body.motivation)
    coder = body.coder or user.user.username
    observation = await on_worker(live, live.observe, session_id, state, source=ObservedBy.API, coder=coder)
    return json_response(ObservationOut.model_validate(observation), status_code=201)


@router.get("/sessions/{session_id}/observations", response_model=list[ObservationOut], dependencies=OBSERVE)
@for_observers
def list_observations(session_id: str, live: LiveDep) -> list[ObservationOut]:
    """Every observation of the session, oldest first."""
    live.get(session_id)  # 404 for a missing session
    return [ObservationOut.model_validate(o) for o in live.store.observations(session_id)]


@router.get("/sessions/{session_id}/world", response_model=WorldOut, dependencies=OBSERVE)
@for_observers
def get_world(session_id: str, live: LiveDep) -> WorldOut:
    """Where the session's state comes from and where its action goes; the action out now and the
    latest observation."""
    snap = live.snapshot(session_id)
    spec = snap.session.spec
    return WorldOut(
        source=spec.source,
        robot=spec.robot.kind,
        performing=None if snap.performing is None else PerformingOut.model_validate(snap.performing),
        latest_observation=None if snap.latest is None else ObservationOut.model_validate(snap.latest),
        observers=list(snap.session.observers),
    )


@router.post("/sessions/{session_id}/done", response_model=PerformingOut, dependencies=SUPERVISE)
async def answer_action(session_id: str, body: RobotAnswerIn, live: LiveDep) -> Response:
    """The operator (or a robot without MQTT) answers the action out: ``done`` or ``failed``; 409
    when ``step`` is not the action out now (nothing changes)."""
    performing = await on_worker(live, live.robot_answered, session_id, body.step, body.status, body.detail)
    return json_response(PerformingOut.model_validate(performing))


@router.post("/sessions/{session_id}/stop", response_model=SessionOut, dependencies=OBSERVE)
@for_observers
async def emergency_stop(session_id: str, user: UserDep, live: LiveDep, blind: BlindDep) -> Response:
    """The emergency stop: the robot is told to stop, the session pauses and every page says so."""
    info = await on_worker(live, live.emergency_stop, session_id, by=user.user.username)
    out = SessionOut.model_validate(info)
    return json_response(out.blinded() if blind else out)


@router.put("/sessions/{session_id}/observers", response_model=SessionOut, dependencies=SUPERVISE)
def give_to_observers(session_id: str, body: ObserversIn, live: LiveDep, blind: BlindDep) -> SessionOut:
    """Give the session to these people to code its child (replaces the list); 422 names one who
    is not a person here."""
    out = SessionOut.model_validate(live.give_to_observers(session_id, body.observers))
    return out.blinded() if blind else out
