"""A decision's answer, written straight from the live layer's records (issue 15, ``docs/scaling.md``).

``DecisionOut`` (``app/web/schemas.py``) is the answer's contract: its OpenAPI schema, its types.
Validating the step and the next proposal into those models again only to write them out was
40 µs of every decision on a live worker (measured in place: about 90 µs, with the caches cold
after the commit). Here the same fields, in the same order, are turned into plain values by the
same rules as the models' (actions by name, states and scores keyed by name, times in UTC, numbers
as ``float`` or ``int``), and pydantic-core writes them with the serialiser the models use, so the
bytes are the models' own: ``tests/web/test_decision_json.py`` compares them with
``DecisionOut.of(outcome).model_dump_json()`` over every kind of step and proposal.

A field added to ``StepOut`` or ``ProposalOut`` must be added here too; that test fails until it is.
"""

from __future__ import annotations

from typing import Any

from pydantic_core import to_json

from app.domain import ACTION_NAMES
from app.engine import StepRecord
from app.live.session import Outcome, PendingProposal
from app.web.schemas import _utc

_A, _B, _C = ACTION_NAMES


def decision_json(outcome: Outcome) -> str:
    """``DecisionOut.of(outcome).model_dump_json()``, byte for byte, without the models."""
    values = step_values(outcome.step)
    nxt = outcome.next_proposal
    values["next_proposal"] = None if nxt is None else proposal_values(nxt)
    # The models write a NaN or an infinity as null (pydantic's default); so does this.
    return to_json(values, inf_nan_mode="null").decode()


def step_values(s: StepRecord) -> dict[str, Any]:
    """A step as ``StepOut`` has it, as plain values."""
    return {
        "step": int(s.step),
        "proposal_id": s.proposal_id,
        "state": _state(s.state),
        "proposed_action": s.proposed_action.label,
        "scores": _floats(s.scores),
        "confidence": float(s.confidence),
        "decision": s.decision.value,
        "executed_action": s.executed_action.label,
        "intervened": bool(s.intervened),
        "state_after": _state(s.state_after),
        "decided_at": _time(s.decided_at),
        "decided_by": s.decided_by,
        "response_time_ms": _float(s.response_time_ms),
        "interventions": int(s.interventions),
        "proposed_counts": _ints(s.proposed_counts),
        "window_s": _float(s.window_s),
        "requires_confirmation": bool(s.requires_confirmation),
        "excluded": bool(s.excluded),
        "exclusion_reason": s.exclusion_reason,
        "excluded_at": _time(s.excluded_at),
    }


def proposal_values(p: PendingProposal) -> dict[str, Any]:
    """A pending proposal as ``ProposalOut`` has it, as plain values."""
    return {
        "proposal_id": p.proposal_id,
        "step": int(p.step),
        "state": _state(p.state),
        "action": None if p.action is None else p.action.label,
        "scores": _floats(p.scores),
        "confidence": float(p.confidence),
        "deadline": _time(p.deadline),
        "proposed_at": _utc(p.proposed_at),
        "countdown_s": _float(p.countdown_s),
        "window_s": _float(p.window_s),
        "requires_confirmation": bool(p.requires_confirmation),
        "waits_because": None if p.waits_because is None else p.waits_because.value,
        "warnings": [
            {
                "step": int(w.step),
                "session_id": w.session_id,
                "reason": w.reason.value,
                "distance": float(w.distance),
            }
            for w in p.warnings
        ],
    }


def _state(values: Any) -> dict[str, float]:
    performance, engagement, motivation = values
    return {
        "performance": float(performance),
        "engagement": float(engagement),
        "motivation": float(motivation),
    }


def _floats(values: Any) -> dict[str, float]:
    a, b, c = values
    return {_A: float(a), _B: float(b), _C: float(c)}


def _ints(values: Any) -> dict[str, int]:
    a, b, c = values
    return {_A: int(a), _B: int(b), _C: int(c)}


def _float(value: Any) -> float | None:
    return None if value is None else float(value)


def _time(value: Any) -> Any:
    return None if value is None else _utc(value)
