"""Sessions whose action goes out into the world and whose child is observed (``docs/robots.md``).

Through the live service's public calls, on a real SQLite file and a fake clock; the robot here is
an ``operator`` (a person who performs the action and says so), which needs no broker: the MQTT
robot's own tests are ``tests/robot`` and ``tests/web/test_real_session.py``.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from app.domain import InvalidSpec, NoticeKind, ObservedBy, RobotStatus, SessionSpec, Status
from app.live.clock import FakeClock
from app.live.errors import Conflict, InvalidRequest
from app.live.robots import Robots
from app.live.service import LiveService
from app.sessions.coaching import session_scorecard
from app.sessions.export import export_table
from tests.live.conftest import spec

OPERATOR = {"kind": "operator", "robot_timeout_s": 10.0}


def observed(**overrides: object) -> SessionSpec:
    return spec(source="observed", settle_s=2.0, **overrides)


def notices(live: LiveService, sid: str) -> list[NoticeKind]:
    attention = live.get(sid).attention
    assert attention is not None
    return [n.kind for n in attention.notices]


def test_an_observed_child_is_proposed_on_only_once_someone_has_coded_them(live: LiveService) -> None:
    sid = live.create(observed()).id
    with pytest.raises(Conflict, match="no pending proposal"):
        live.proposal(sid)
    live.observe(sid, {"performance": 0.2, "engagement": 0.9, "motivation": 0.1}, source=ObservedBy.API)
    proposal = live.proposal(sid)
    assert proposal.step == 0 and proposal.state == pytest.approx((0.2, 0.9, 0.1))


def test_the_state_after_is_the_first_observation_after_the_action(
    live: LiveService, clock: FakeClock
) -> None:
    sid = live.create(observed()).id
    live.observe(sid, (0.2, 0.5, 0.5), source=ObservedBy.OBSERVER, coder="olu")
    first = live.proposal(sid)
    outcome = live.decide(sid, first.proposal_id, None)
    assert outcome.next_proposal is None  # the child has not been seen since the action
    assert outcome.step.state_source is ObservedBy.OBSERVER and outcome.step.state_coder == "olu"
    clock.advance(1.0)
    live.observe(sid, (0.6, 0.7, 0.8), source=ObservedBy.MQTT)
    step = live.history(sid)[0]
    assert step.state_after == pytest.approx((0.6, 0.7, 0.8))
    assert step.reward == pytest.approx(0.4)  # the change in performance
    nxt = live.proposal(sid)
    assert nxt.step == 1 and nxt.state == pytest.approx((0.6, 0.7, 0.8))
    assert live.decide(sid, nxt.proposal_id, None).step.state_source is ObservedBy.MQTT


def test_with_no_fresh_observation_the_latest_is_the_state_after_once_it_settles(
    live: LiveService, clock: FakeClock
) -> None:
    sid = live.create(observed()).id
    live.observe(sid, (0.3, 0.3, 0.3), source=ObservedBy.API)
    live.decide(sid, live.proposal(sid).proposal_id, None)
    clock.advance(1.9)
    live.expire_due()
    with pytest.raises(Conflict):
        live.proposal(sid)  # still settling
    clock.advance(0.2)
    live.expire_due()
    assert live.history(sid)[0].state_after == pytest.approx((0.3, 0.3, 0.3))
    assert live.proposal(sid).step == 1


def test_the_operator_performs_and_the_next_proposal_waits_for_their_done(
    live: LiveService, clock: FakeClock
) -> None:
    sid = live.create(spec(robot=OPERATOR)).id
    first = live.proposal(sid)
    live.decide(sid, first.proposal_id, "waving")
    snapshot = live.snapshot(sid)
    assert snapshot.proposal is None and snapshot.performing is not None
    assert snapshot.performing.action.label == "waving" and snapshot.performing.delivered
    with pytest.raises(Conflict, match="not the action"):
        live.robot_answered(sid, 5, "done")  # not the pending one: refused, nothing changes
    clock.advance(1.5)
    live.robot_answered(sid, 0, "done")
    step = live.history(sid)[0]
    assert step.robot_status is RobotStatus.DONE and step.robot_done_at and step.decided_at
    assert (step.robot_done_at - step.decided_at).total_seconds() == pytest.approx(1.5)
    assert live.proposal(sid).step == 1
    with pytest.raises(Conflict):
        live.robot_answered(sid, 0, "done")  # a repeat of an answered step


def test_a_silent_robot_pauses_the_session_and_says_so(live: LiveService, clock: FakeClock) -> None:
    sid = live.create(spec(robot=OPERATOR)).id
    live.decide(sid, live.proposal(sid).proposal_id, None)
    clock.advance(10.5)
    live.expire_due()
    info = live.get(sid)
    assert info.status is Status.PAUSED and NoticeKind.ROBOT in notices(live, sid)
    assert live.history(sid)[0].robot_status is RobotStatus.TIMEOUT
    assert info.step_count == 1  # no other step ran
    live.resume(sid)
    assert live.proposal(sid).step == 1 and NoticeKind.ROBOT not in notices(live, sid)


def test_a_failed_action_pauses_with_the_robots_words(live: LiveService) -> None:
    sid = live.create(spec(robot=OPERATOR)).id
    live.decide(sid, live.proposal(sid).proposal_id, None)
    live.robot_answered(sid, 0, "failed", "the arm is blocked")
    attention = live.get(sid).attention
    assert attention is not None and "the arm is blocked" in attention.notices[-1].message
    assert live.get(sid).status is Status.PAUSED
    assert live.history(sid)[0].robot_status is RobotStatus.FAILED


def test_the_emergency_stop_pauses_and_records_the_action_in_progress(live: LiveService) -> None:
    sid = live.create(spec(robot=OPERATOR)).id
    live.decide(sid, live.proposal(sid).proposal_id, None)
    info = live.emergency_stop(sid, by="ana")
    assert info.status is Status.PAUSED
    attention = live.get(sid).attention
    assert attention is not None and attention.notices[-1].kind is NoticeKind.STOPPED
    assert "Emergency stop by ana" in attention.notices[-1].message
    assert live.history(sid)[0].robot_status is RobotStatus.STOPPED
    with pytest.raises(Conflict):
        live.robot_answered(sid, 0, "done")  # the stopped action's late answer changes nothing
    live.resume(sid)
    assert live.proposal(sid).step == 1


def test_the_emergency_stop_of_a_waiting_proposal_keeps_it(live: LiveService) -> None:
    sid = live.create(spec()).id
    pending = live.proposal(sid)
    live.emergency_stop(sid, by=None)
    assert live.get(sid).status is Status.PAUSED and live.get(sid).step_count == 0
    live.resume(sid)
    assert live.proposal(sid).proposal_id == pending.proposal_id


@pytest.mark.parametrize(
    ("state", "words"),
    [
        ({"performance": 1.2, "engagement": 0.5, "motivation": 0.5}, "performance must be a number in"),
        ({"performance": "0.5", "engagement": 0.5, "motivation": 0.5}, "performance must be a number"),
        ({"performance": 0.5, "engagement": 0.5}, "missing motivation"),
        ({"performance": 0.5, "engagement": 0.5, "motivation": 0.5, "mood": 1}, "unknown mood"),
        ((0.5, float("nan"), 0.5), "engagement must be a number in"),
        ((0.5, 0.5), "3 values"),
    ],
)
def test_a_bad_observation_is_refused_and_nothing_is_stored(
    live: LiveService, state: object, words: str
) -> None:
    sid = live.create(observed()).id
    with pytest.raises(InvalidRequest, match=words):
        live.observe(sid, state, source=ObservedBy.API)  # type: ignore[arg-type]
    assert live.store.observations(sid) == []


def test_observations_of_a_simulated_or_ended_session_are_refused(live: LiveService) -> None:
    simulated = live.create(spec()).id
    with pytest.raises(Conflict, match="simulated"):
        live.observe(simulated, (0.5, 0.5, 0.5), source=ObservedBy.API)
    ended = live.create(observed()).id
    live.end(ended)
    with pytest.raises(Conflict, match="ended"):
        live.observe(ended, (0.5, 0.5, 0.5), source=ObservedBy.API)
    assert live.store.observations(ended) == []


def test_a_restart_while_the_action_is_out_pauses_and_sends_it_again_on_resume(
    make_live: Callable[..., LiveService], make_store: Callable[..., object], clock: FakeClock
) -> None:
    first = make_live()
    sid = first.create(observed(robot=OPERATOR)).id
    first.observe(sid, (0.4, 0.4, 0.4), source=ObservedBy.API)
    proposal = first.proposal(sid)
    first.decide(sid, proposal.proposal_id, None)
    first.stop()
    again = make_live()  # another process on the same database file
    info = again.get(sid)
    assert info.status is Status.PAUSED and NoticeKind.ROBOT in notices(again, sid)
    again.resume(sid)
    snap = again.snapshot(sid)
    assert snap.performing is not None and snap.performing.step == 0 and snap.performing.delivered
    again.robot_answered(sid, 0, "done")
    clock.advance(0.5)
    again.observe(sid, (0.9, 0.9, 0.9), source=ObservedBy.API)
    assert again.history(sid)[0].state_after == pytest.approx((0.9, 0.9, 0.9))
    assert again.proposal(sid).step == 1


def test_an_observed_child_has_no_expert_to_coach_with() -> None:
    with pytest.raises(InvalidSpec, match="coach"):
        observed(coach=True).validate()
    with pytest.raises(InvalidSpec, match="broker"):
        spec(robot={"kind": "mqtt"}).validate()
    with pytest.raises(InvalidSpec, match="unknown robot setting"):
        spec(robot={"kind": "operator", "speed": 2})
    with pytest.raises(InvalidSpec, match="broker"):
        spec(robot={"kind": "mqtt", "broker": "mqtt://localhost:65536"}).validate()  # no such port


def test_a_sessions_broker_is_known_however_its_url_is_spelt() -> None:
    robot = spec(robot={"kind": "mqtt", "broker": "mqtt://LocalHost"}).validate().robot
    assert Robots.on_broker(robot, "mqtt://localhost:1883")  # the links' spelling of it
    assert not Robots.on_broker(robot, "mqtt://localhost:1884")
    assert not Robots.on_broker(spec(robot=OPERATOR).robot, "mqtt://localhost:1883")


def test_an_observed_sessions_export_and_scorecard_have_no_expert(
    live: LiveService, clock: FakeClock
) -> None:
    sid = live.create(observed(robot=OPERATOR)).id
    for step in range(3):
        live.observe(sid, (0.1 * step, 0.5, 0.5), source=ObservedBy.OBSERVER, coder="olu")
        live.decide(sid, live.proposal(sid).proposal_id, "waving")
        live.robot_answered(sid, step, "done")
        clock.advance(0.5)
    live.observe(sid, (0.9, 0.9, 0.9), source=ObservedBy.API)
    rows = export_table(live.store, [live.get(sid)]).to_pylist()
    assert [r["state_source"] for r in rows] == ["observer"] * 3
    assert [r["state_coder"] for r in rows] == ["olu"] * 3
    assert [r["robot_status"] for r in rows] == ["done"] * 3
    assert all(r["robot_done_at"] is not None for r in rows)
    assert [r["expert_action"] for r in rows] == [None] * 3  # absent, not a guess
    assert [r["decision_quality"] for r in rows] == [None] * 3
    assert rows[0]["source"] == "observed" and '"kind": "operator"' in rows[0]["robot"]
    card = session_scorecard(live.store, sid)
    assert card.steps == 3 and card.agreement is None and card.errors == {}
    assert card.robot_agreement is None and card.expert_final_performance is None
    assert card.final_performance == pytest.approx(0.9)
    attention = live.get(sid).attention
    assert attention is not None and attention.good_refused is None


def test_why_a_session_paused_is_said_again_after_a_restart(make_live: Callable[..., LiveService]) -> None:
    first = make_live()
    sid = first.create(spec(robot=OPERATOR)).id
    first.emergency_stop(sid, by="ana")
    first.stop()
    again = make_live()  # another process on the same database file
    attention = again.get(sid).attention
    assert again.get(sid).status is Status.PAUSED
    assert attention is not None and attention.notices[-1].kind is NoticeKind.STOPPED
    assert "Emergency stop by ana" in attention.notices[-1].message
    again.resume(sid)
    assert NoticeKind.STOPPED not in notices(again, sid)
    assert again.store.get_session(sid).notice is None  # cleared where it is kept, too
