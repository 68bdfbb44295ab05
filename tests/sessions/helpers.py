"""Small builders shared by the storage tests."""

from __future__ import annotations

from dataclasses import replace
from datetime import UTC, datetime, timedelta

from app.domain import SessionSpec
from app.engine import StepRecord
from app.sessions.build import build_interaction
from app.sessions.coaching import expert_action
from app.store import SessionInfo, Store
from app.supervisor import ImperfectSupervisor, ScriptedSupervisor


def run_session(
    store: Store,
    spec: SessionSpec,
    steps: int,
    *,
    live: bool = True,
    created_at: datetime | None = None,
) -> tuple[SessionInfo, list[StepRecord]]:
    """A stored session of ``steps`` steps, each with the expert's choice (as the live layer and
    the batch runs store them); ``live`` stores proposal ids and times like the web app."""
    assert spec.motivation_threshold is not None and spec.engagement_threshold is not None
    base = ScriptedSupervisor(spec.motivation_threshold, spec.engagement_threshold)
    sup = ImperfectSupervisor(base, wrong_p=0.05, miss_p=0.1, seed=spec.seed)
    info = store.create_session(spec, created_at=created_at)
    interaction = build_interaction(spec)
    records = []
    t0 = datetime(2026, 12, 1, 9, 0, tzinfo=UTC)
    for i in range(steps):
        record = interaction.step(sup)
        records.append(record)
        if live:
            proposed = t0 + timedelta(seconds=3 * i)
            record = replace(
                record,
                proposal_id=f"{info.id[:8]}-{i}",
                proposed_at=proposed,
                deadline=proposed + timedelta(seconds=3),
                decided_at=proposed + timedelta(milliseconds=record.response_time_ms or 3000),
            )
            records[-1] = record
            info = store.append_step(info.id, record, expert=expert_action(record.state, spec))
    if not live:
        info = store.append_steps(info.id, records, [expert_action(r.state, spec) for r in records])
    return info, records
