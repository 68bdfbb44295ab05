"""Rebuilding a session: its child and learner from the settings and seed, then its decision log.

The decision log is the source of truth. :func:`resume_interaction` makes a fresh env and
learner exactly as :func:`build_interaction` made them when the session started, then
``Interaction.replay`` re-applies every stored step: the env's values and RNG and the learner's
weights, optimiser and RNG come out as they were, so the next proposal is the one that was
pending (the pending proposal's id and deadline are on the session row).

Checkpoints are a cache: one at step 0 holds a pretrained learner's state (so a session does not
depend on its model file staying where it was); later ones hold the env's and the learner's whole
state, so that a long session replays only the steps after its latest checkpoint. Replay checks
every step against the log, so a stale checkpoint is noticed and skipped.
"""

from __future__ import annotations

import contextlib
from collections import defaultdict
from typing import Any

from app.domain import InvalidSpec, SessionSpec
from app.engine import Interaction, SavesState, StepRecord
from app.learner import make_learner
from app.sessions.model_files import ModelShelf, dumps, load_model, loads
from app.sessions.observed import ObservedChild
from app.sim.child import PROFILES, ChildEnv, ChildProfile, ProfileChange, ThresholdDrift
from app.store import SessionInfo, Store, StoreError


def make_env(spec: SessionSpec) -> ChildEnv | ObservedChild:
    """The session's child: simulated, or observed (its state comes from people and sensors)."""
    if spec.observed:
        return ObservedChild()
    motivation, engagement = spec.thresholds
    change = None
    if spec.change_at is not None and spec.change_to is not None:
        changed = PROFILES[spec.change_to.value]
        change = ProfileChange(spec.change_at, changed)
    drift = ThresholdDrift(float(spec.drift), spec.drift_steps) if spec.drift else None  # 0: none
    return ChildEnv(
        ChildProfile(motivation, engagement, spec.profile.value),
        change=change,
        drift=drift,
        observation_noise=float(spec.observation_noise),
    )


def load_pretrained_state(spec: SessionSpec, shelf: ModelShelf | None = None) -> dict[str, Any] | None:
    """The state dict of the session's pretrained model (``None`` if it has none).

    With ``shelf`` (sessions from the web), ``spec.pretrained`` is a model's name in the models
    folder; without, a path (the command line's ``--pretrained``).
    """
    return _load_pretrained(spec, shelf)[0]


def _load_pretrained(
    spec: SessionSpec, shelf: ModelShelf | None = None
) -> tuple[dict[str, Any] | None, list[str]]:
    """The pretrained model's state and the sessions it was trained on (``sparc retrain``)."""
    if spec.pretrained is None:
        return None, []
    loaded = load_model(spec.pretrained) if shelf is None else shelf.load(spec.pretrained)
    name, _config, state, metadata = loaded
    if name != spec.learner:
        raise InvalidSpec(
            f"the model {spec.pretrained!r} is a {name} learner, but the session uses {spec.learner}"
        )
    sessions = metadata.get("sessions")
    return state, [str(s) for s in sessions] if isinstance(sessions, list) else []


def build_interaction(spec: SessionSpec, pretrained_state: dict[str, Any] | None = None) -> Interaction:
    """A fresh interaction for the session's settings: env and learner seeded, env reset.

    ``pretrained_state`` is loaded into the learner; without it, ``spec.pretrained`` is read
    from its file.
    """
    spec.validate()
    try:
        learner = make_learner(spec.learner, seed=spec.seed, **spec.learner_config)
    except (TypeError, ValueError) as err:
        raise InvalidSpec(f"cannot make the {spec.learner} learner: {err}") from err
    if pretrained_state is None and spec.pretrained is not None:
        pretrained_state = load_pretrained_state(spec)
    if pretrained_state is not None:
        try:
            learner.load_state_dict(pretrained_state)
        except (KeyError, RuntimeError, ValueError, TypeError) as err:
            raise InvalidSpec(f"the pretrained model does not fit the {spec.learner} learner: {err}") from err
    interaction = Interaction(make_env(spec), learner, condition=spec.condition)
    interaction.reset(seed=spec.seed)
    return interaction


def start_session(
    store: Store, spec: SessionSpec, *, shelf: ModelShelf | None = None, owner: str | None = None
) -> tuple[SessionInfo, Interaction]:
    """Create the session and its interaction; a pretrained model's state is kept in the database."""
    state, prior = _load_pretrained(spec, shelf)
    interaction = build_interaction(spec, state)
    info = store.create_session(spec, owner=owner)
    if state is not None:
        store.save_checkpoint(info.id, 0, dumps({"learner": state, "prior_sessions": prior}))
    return info, interaction


def prior_sessions(store: Store, info: SessionInfo) -> list[str]:
    """The sessions the session's pretrained model was trained on (its warnings draw on them too)."""
    if info.spec.pretrained is None:
        return []
    if 0 in store.checkpoints(info.id):
        payload = loads(store.load_checkpoint(info.id, 0), what="the session's pretrained model")
        return [str(s) for s in payload.get("prior_sessions", [])]
    try:
        return _load_pretrained(info.spec)[1]
    except (StoreError, InvalidSpec):
        return []  # the model file is gone: the session still runs, its warnings without them


#: After replaying at least this many steps, resume caches a checkpoint so the next resume is short.
CHECKPOINT_AFTER = 200


def save_checkpoint(store: Store, session_id: str, interaction: Interaction) -> int | None:
    """Cache the interaction's env and learner state at its current step; returns the step.

    Only between steps (no pending proposal: proposing may advance the learner's RNG) and only
    for an env that can save its state; otherwise nothing is cached and ``None`` is returned.
    """
    if interaction.pending is not None or not isinstance(interaction.env, SavesState):
        return None
    if interaction.step_index == 0:
        return None
    payload = interaction.snapshot()
    store.save_checkpoint(session_id, interaction.step_index, dumps(payload))
    return interaction.step_index


def _from_checkpoint(info: SessionInfo, payload: dict[str, Any]) -> Interaction:
    interaction = build_interaction(info.spec, payload["learner"])
    interaction.restore(payload)
    return interaction


def initial_interaction(store: Store, info: SessionInfo) -> Interaction:
    """The session's interaction as it started: before its first step, pretrained if it was."""
    state = None
    if info.spec.pretrained is not None:
        if 0 in store.checkpoints(info.id):
            payload = loads(store.load_checkpoint(info.id, 0), what="the session's pretrained model")
            state = payload["learner"]
        else:
            state = load_pretrained_state(info.spec)
    return build_interaction(info.spec, state)


def _replay(interaction: Interaction, store: Store, session_id: str) -> tuple[int, list[StepRecord]]:
    """Replay the log from the interaction's step; the exclusions still to forget at the end.

    Each exclusion is queued just before the step that was pending when it was made, so the
    learner forgets at the same point of the sequence as it did live (bit for bit).
    """
    start = interaction.step_index
    forget: dict[int, list[StepRecord]] = defaultdict(list)
    for excluded in store.steps(session_id, excluded_only=True):
        if excluded.excluded_before_step is not None and excluded.excluded_before_step >= start:
            forget[excluded.excluded_before_step].append(excluded)
    records = store.steps(session_id, start=start)
    observed = isinstance(interaction.env, ObservedChild)
    for record in records:
        try:
            for excluded in forget.pop(record.step, ()):
                interaction.exclude(excluded)
            if observed:  # each proposal was made on the observation of its time
                interaction.observe(record.state)
            interaction.replay(record)
        except ValueError as err:
            raise StoreError(f"cannot resume session {session_id}: {err}") from err
    return len(records), forget.pop(interaction.step_index, [])


def resume_interaction(store: Store, session_id: str, *, use_checkpoints: bool = True) -> Interaction:
    """The session's interaction as it stood after its last stored step.

    Starts from the latest cached checkpoint (if any, and if it replays cleanly) and replays the
    stored steps after it; a long replay leaves a new checkpoint behind. Exclusions made while
    the last proposal was pending are queued again, to be forgotten before the next decision.
    """
    info = store.get_session(session_id)
    interaction: Interaction | None = None
    if use_checkpoints:
        for step in reversed([s for s in store.checkpoints(session_id) if 0 < s <= info.step_count]):
            try:
                interaction = _from_checkpoint(info, loads(store.load_checkpoint(session_id, step)))
                replayed, tail = _replay(interaction, store, session_id)
            except (StoreError, KeyError, TypeError, ValueError, RuntimeError):
                interaction = None
                continue  # a stale or unreadable cache entry: the log is the truth, try an older one
            break
    if interaction is None:
        interaction = initial_interaction(store, info)
        replayed, tail = _replay(interaction, store, session_id)
    if use_checkpoints and replayed >= CHECKPOINT_AFTER:
        _try_checkpoint(store, session_id, interaction)
    for excluded in tail:
        interaction.exclude(excluded)
    return interaction


def _try_checkpoint(store: Store, session_id: str, interaction: Interaction) -> None:
    # A cache: failing to write it (full disk, read-only database) must not fail the resume.
    with contextlib.suppress(StoreError):
        save_checkpoint(store, session_id, interaction)
