"""Messages a person reads on the pages: form problems, refused decisions, file names.

The JSON API keeps its own wording (scripts match it; ``docs/api.md``). A page says the same
things for the trainee in front of it: which field is wrong and what it takes, what another
window already decided, why nothing more can be decided.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Iterable
from typing import Any

from pydantic import ValidationError

from app.domain import COUNTDOWN_MAX_S, COUNTDOWN_MIN_S, NAME_MAX, DecisionKind, Status
from app.engine import StepRecord
from app.live.snapshot import Snapshot
from app.store import SessionInfo
from app.web.present import number

#: The new-session form's fields: their label and what they take.
FIELDS: dict[str, tuple[str, str]] = {
    "name": ("Name", f"at most {NAME_MAX} characters"),
    "profile": ("Child profile", "one of the listed children"),
    "motivation_threshold": ("Motivation threshold", "a number from 0 to 1"),
    "engagement_threshold": ("Engagement threshold", "a number from 0 to 1"),
    "learner": ("Learner", "one of the listed learners"),
    "seed": ("Seed", "a whole number, 0 or more (or empty for a random one)"),
    "countdown_s": (
        "Countdown",
        f"a number of seconds from {number(COUNTDOWN_MIN_S)} to {number(COUNTDOWN_MAX_S)} "
        "(or tick “no countdown”)",
    ),
    "pretrained": ("Pretrained model", "the name of a model in the server's models folder"),
}
#: Where a field of the API body comes from on the form.
_FORM_FIELD = {"child": "profile", "supervisor_kind": "profile"}


def _field(loc: Iterable[Any]) -> str:
    names = [str(x) for x in loc if not isinstance(x, int)]
    for name in reversed(names):
        if name in FIELDS:
            return name
    return _FORM_FIELD.get(names[0], "name") if names else "name"


#: A refused value is said back whole up to this many characters (then its start and its length).
ECHO_MAX = 40


def problem(field: str, given: object) -> str:
    """One field's problem in a sentence: what it takes, and what was given."""
    label, rule = FIELDS[field]
    if given is None or (isinstance(given, str) and not given.strip()):
        return f"{label} is missing: it must be {rule}."
    text = str(given)
    if len(text) > ECHO_MAX:  # a long value is named by its start and its length, not echoed whole
        return f"{label} must be {rule}; “{text[:ECHO_MAX]}…” ({len(text):,} characters) is not."
    return f"{label} must be {rule}; “{text}” is not."


def form_problems(exc: ValidationError) -> dict[str, str]:
    """The form's problems, one per field (``ValidationError`` of the API body it stands for)."""
    errors = exc.errors()
    fields = [(_field(e["loc"]), e.get("input")) for e in errors]
    named = {f for f, _ in fields}
    out: dict[str, str] = {}
    for field, given in fields:
        # A custom child fails both halves of "a named child or thresholds": keep the thresholds'.
        if field == "profile" and named & {"motivation_threshold", "engagement_threshold"}:
            continue
        out.setdefault(field, problem(field, given if not isinstance(given, dict) else None))
    return out


def spec_problems(message: str) -> dict[str, str]:
    """A refusal from below (a setting out of range, a model that cannot be loaded), per field.

    Those messages start with the setting's name or speak of the model; anything else is the
    form's as a whole (key ``"form"``).
    """
    for field, (label, rule) in FIELDS.items():
        if message.startswith((f"{field} ", f"{field}:")):
            return {field: f"{label} must be {rule}."}
    if "model" in message or "pretrained" in message:
        return {"pretrained": f"Pretrained model: {message.rstrip('.')}."}
    return {"form": message[:1].upper() + message[1:]}


def decided_elsewhere(step: StepRecord) -> str:
    """Why a decision on an already decided step was refused, for the person who clicked."""
    ran = step.executed_action.label
    if step.decision is DecisionKind.TIMED_OUT:
        return f"Too late: the time ran out and the robot's proposal, {ran}, ran."
    if step.decision is DecisionKind.ACCEPTED:
        return f"Another window decided this step first: accepted {ran}."
    return f"Another window decided this step first: overridden with {ran}."


def not_deciding(info: SessionInfo) -> str:
    """Why a paused or ended session takes no decision."""
    if info.status is Status.PAUSED:
        return "The session is paused: resume it to decide."
    if info.status is Status.ENDED:
        return "The session has ended: there is nothing more to decide."
    return "That proposal is no longer the current one; the page now shows the current one."


def refusal(snap: Snapshot, proposal_id: str) -> str:
    """Why a decision on ``proposal_id`` was refused, given the session as it is now."""
    for step in reversed(snap.history):
        if step.proposal_id == proposal_id:
            return decided_elsewhere(step)
    return not_deciding(snap.session)


def control_refused(verb: str, info: SessionInfo) -> str:
    """Why pause, resume or end was refused."""
    if info.status is Status.ENDED:
        return f"The session has ended: it cannot be {'paused' if verb == 'pause' else 'resumed'}."
    return f"Could not {verb} the session."


def export_filename(info: SessionInfo, fmt: str) -> str:
    """A download's name: the session's name and date, ``trainee-3-first-try-2026-12-14.csv``."""
    ascii_name = unicodedata.normalize("NFKD", info.name).encode("ascii", "ignore").decode()
    slug = re.sub(r"[^a-z0-9]+", "-", ascii_name.lower()).strip("-")[:60].strip("-") or "session"
    day = f"{info.created_at:%Y-%m-%d}"
    return f"{slug}.{fmt}" if day in slug else f"{slug}-{day}.{fmt}"
