"""Whose step is it: the one rule that says whether a step counts as the person's decision.

A step counts as the person's when they decided it (a key, a pointer, a script of theirs through
the API) or let its countdown run out while a page of the session was open and visible. A step
whose countdown ran out while no page of the session was open and visible (``watched`` false) is
not theirs: nobody saw the proposal, so nobody accepted it (``docs/supervision.md``, "The record").
Steps stored before the record said how they were decided (``input`` null) count, as they did.

The scorecard (:mod:`app.sessions.coaching`), the progress view (:mod:`app.sessions.progress`)
and a study's results use :func:`left_out_reason` and nothing else to decide.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from app.domain import StepInput
from app.engine import StepRecord

#: Why a step is left out: its countdown ran out with no page of the session open and visible.
UNWATCHED = "ran while no page of the session was open and visible"


def left_out_reason(record: StepRecord) -> str | None:
    """Why ``record`` does not count as the person's decision; ``None``: it counts."""
    if record.input is StepInput.TIMER and record.watched is False:
        return UNWATCHED
    return None


def counts_as_persons(record: StepRecord) -> bool:
    """Whether ``record`` counts as the person's decision (:func:`left_out_reason` is ``None``)."""
    return left_out_reason(record) is None


@dataclass(frozen=True, slots=True)
class LeftOut:
    """Steps a count left out, for one reason."""

    reason: str
    steps: tuple[int, ...]

    @property
    def words(self) -> str:
        """``"3 steps left out: ran while …"``."""
        n = len(self.steps)
        return f"{n} step{'' if n == 1 else 's'} left out: {self.reason}"


def persons_steps(records: Iterable[StepRecord]) -> tuple[list[StepRecord], tuple[LeftOut, ...]]:
    """The steps that count as the person's, in order, and those left out, by reason."""
    kept: list[StepRecord] = []
    out: dict[str, list[int]] = {}
    for record in records:
        reason = left_out_reason(record)
        if reason is None:
            kept.append(record)
        else:
            out.setdefault(reason, []).append(record.step)
    return kept, tuple(LeftOut(reason, tuple(steps)) for reason, steps in out.items())


def left_out_words(left_out: Sequence[LeftOut]) -> str:
    """Every reason in one sentence (empty when nothing was left out)."""
    return "; ".join(item.words for item in left_out) + ("." if left_out else "")
