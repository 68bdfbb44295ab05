"""The supervised loop, written once: observe, propose, decide, execute, learn.

The CLI, the storage layer, the live web sessions, the benchmarks and the tests all drive
interactions through :class:`Interaction`; :func:`run` is the batch form for scripted supervisors.
There is no I/O here: callers persist each :class:`StepRecord` themselves (the live layer commits
it before it shows the result or makes the next proposal).

Conditions (see ``docs/engine.md``):

- ``supervised``: the supervisor's action runs; an intervention is a step where it differs from
  the proposal; the learner learns from the executed action.
- ``unsupervised``: the proposal runs whatever the supervisor thinks; the supervisor is still
  asked, so an intervention counts a disagreement (the paper's random baseline). The learner
  learns from the executed action, which is its own: without a supervisor it has no teacher.
- ``autonomous``: the proposal runs and the learner is frozen (evaluation of a trained policy);
  if a supervisor is given, disagreements are counted as in ``unsupervised``.
- ``wizard`` (Wizard-of-Oz): the proposal is kept but not shown; the supervisor must name every
  action (``chosen``), which runs and is an intervention; the learner learns from it (it watches).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import datetime
from typing import Any, Protocol, runtime_checkable

import numpy as np

from app.domain import (
    N_ACTIONS,
    Action,
    Condition,
    Decision,
    DecisionKind,
    ObservedBy,
    Proposal,
    RobotStatus,
    StepInput,
)
from app.learner.base import Forgets, Learner

State = tuple[float, float, float]

Supervisor = Callable[[np.ndarray, int], "int | Decision | None"]
"""Anything that, given the observation and the proposed action, returns the action to run.

It may return ``None`` (no response before the countdown ran out: the proposal runs) or a
:class:`~app.domain.Decision` when it also reports its response time.
"""


@runtime_checkable
class SavesState(Protocol):
    """An environment that can save and restore its whole state (``ChildEnv`` can)."""

    def get_state(self) -> dict[str, Any]: ...

    def set_state(self, saved: dict[str, Any]) -> None: ...


@dataclass(frozen=True, slots=True)
class StepRecord:
    """Everything that happened in one step, in the order it happened.

    The one shape of a step from the engine to the edge: storage writes and reads it, the live
    layer keeps and publishes it, the API serialises it. ``proposal_id`` to ``requires_confirmation``
    are the live countdown's: the engine leaves them empty and the live layer fills them (batch
    runs keep them empty). The ``excluded*`` fields are a later write: the supervisor took back
    what the learner learnt from the step (the action had run; that stays in the log).
    """

    step: int
    """Index of the step in the interaction, from 0."""
    state: State
    """The observation the proposal was made on (performance, engagement, motivation)."""
    proposed_action: Action
    scores: tuple[float, ...]
    """The learner's score per action for ``state``."""
    confidence: float
    decision: DecisionKind
    supervisor_action: Action | None
    """What the supervisor chose (or, unsupervised, would have chosen); ``None`` if no response."""
    executed_action: Action
    intervened: bool
    """Supervised: the executed action differs from the proposal. Otherwise: the supervisor disagreed."""
    state_after: State
    reward: float = 0.0
    """The environment's reward for the step (for the child model: the change in performance)."""
    response_time_ms: float | None = None
    interventions: int = 0
    """Interventions of the interaction up to and including this step (the paper's figure 5)."""
    proposed_counts: tuple[int, ...] = ()
    """Proposals per action up to and including this step (the paper's figure 5)."""
    proposal_id: str | None = None
    proposed_at: datetime | None = None
    deadline: datetime | None = None
    """When the proposal would have run by itself; ``None``: no countdown."""
    decided_at: datetime | None = None
    decided_by: str | None = None
    """The username of who decided (the live layer fills it); ``None``: a time-out or a batch run."""
    window_s: float | None = None
    """The window the proposal was given (s); ``None``: it waited for an explicit decision."""
    requires_confirmation: bool = False
    """The proposal could not run by itself (no deadline): it waited for an accept or override."""
    excluded: bool = False
    """The learner was told to forget this step (``docs/supervision.md``)."""
    exclusion_reason: str | None = None
    excluded_at: datetime | None = None
    excluded_before_step: int | None = None
    """The step that was pending when this one was excluded: the learner forgot it just before
    learning from that step (resume replays the forgetting at the same point)."""
    input: StepInput | None = None
    """How the decision reached the server (a key, a pointer, the API, or the countdown ran out);
    ``None``: a batch run, or a step stored before the record said so."""
    watched: bool | None = None
    """Whether a page of the session was open and visible when the step was decided; ``None``: no
    page of the session was ever open (an API-driven session), a batch run, or an older step."""
    state_source: ObservedBy | None = None
    """Who or what gave ``state`` (the simulated child, an observer, the API, MQTT); ``None``: a
    batch run, or a step stored before the record said so (both simulated)."""
    state_coder: str | None = None
    """Who coded ``state``: the observer's username, or the ``coder`` a sensor named."""
    robot_status: RobotStatus | None = None
    """How the robot (or the operator) answered the action; ``None``: no robot, or not yet."""
    robot_done_at: datetime | None = None
    """When the robot's (or the operator's) answer came."""


def _as_state(obs: Any) -> State:
    arr = np.asarray(obs, dtype=np.float64).reshape(-1)
    if arr.shape != (3,):
        raise ValueError(f"expected an observation of 3 values, got shape {np.shape(obs)}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _normalise(answer: int | Decision | None) -> Decision:
    if isinstance(answer, Decision):
        decision = answer
    elif answer is None:
        decision = Decision(None)
    else:
        decision = Decision(int(answer))
    if decision.action is not None and not 0 <= decision.action < N_ACTIONS:
        raise ValueError(f"supervisor returned action {decision.action!r}, expected 0..{N_ACTIONS - 1}")
    return decision


class Interaction:
    """One interaction between a learner and an environment, advanced one step at a time.

    ``propose()`` observes and asks the learner (idempotent until the step is decided);
    ``decide()`` takes the supervisor's answer, executes, learns and returns the record.
    Live sessions call the two halves separately, with a countdown in between; ``step()``
    does both with a supervisor callable.
    """

    def __init__(
        self,
        env: Any,
        learner: Learner,
        *,
        condition: Condition | str = Condition.SUPERVISED,
    ) -> None:
        self.env = env
        self.learner = learner
        self.condition: Condition = Condition.parse(condition)
        self.step_index = 0
        self._obs: np.ndarray | None = None
        self._pending: Proposal | None = None
        # Running counts for the records (interventions, proposals per action).
        self._interventions = 0
        self._proposed = [0] * N_ACTIONS
        # Decided steps the learner is to forget before its next update: (step, obs, action).
        self._forget: list[tuple[int, np.ndarray, int]] = []

    # -- lifecycle ---------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> State:
        """Reset the environment (seeded) and forget any pending proposal."""
        obs, _info = self.env.reset(seed=seed)
        self._obs = np.asarray(obs, dtype=np.float32)
        self._pending = None
        self.step_index = 0
        self._interventions, self._proposed = 0, [0] * N_ACTIONS
        self._forget = []
        return _as_state(self._obs)

    def set_condition(self, condition: Condition | str) -> None:
        """Carry on in another condition (e.g. autonomous evaluation after supervised training)."""
        self.condition = Condition.parse(condition)

    @property
    def observation(self) -> np.ndarray:
        """The current observation (call ``reset`` first)."""
        if self._obs is None:
            raise RuntimeError("call reset() before stepping the interaction")
        return self._obs

    def observe(self, state: State) -> None:
        """The child's state as seen from outside (an observer, a sensor): the next proposal is
        made on it. Only between steps; the environment is told too if it keeps what it is shown
        (``app.sessions.observed.ObservedChild``)."""
        if self._pending is not None:
            raise RuntimeError("cannot observe while a proposal is pending: it was made on the last state")
        obs = np.asarray(_as_state(state), dtype=np.float32)
        shown = getattr(self.env, "observe", None)
        if callable(shown):
            shown(obs)
        self._obs = obs

    @property
    def pending(self) -> Proposal | None:
        """The proposal awaiting a decision, if any."""
        return self._pending

    # -- save and restore (a cache; the decision log stays the truth) --------------------------

    def snapshot(self) -> dict[str, Any]:
        """The whole interaction between two steps: step, observation, env and learner state.

        Needs an env with ``get_state()`` (``ChildEnv`` has one) and no pending proposal
        (proposing may advance the learner's RNG).
        """
        if self._pending is not None or self._forget:
            raise RuntimeError("cannot snapshot an interaction with a pending proposal or exclusion")
        if not isinstance(self.env, SavesState):
            raise TypeError(f"{type(self.env).__name__} cannot save its state (no get_state())")
        return {
            "step": self.step_index,
            "obs": [float(v) for v in np.asarray(self.observation, dtype=np.float64)],
            "env": self.env.get_state(),
            "learner": self.learner.state_dict(),
            "tally": {"interventions": self._interventions, "proposed": list(self._proposed)},
        }

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Continue from what :meth:`snapshot` returned, bit for bit."""
        tally = snapshot["tally"]  # a KeyError for a snapshot of an older version: not usable
        if snapshot.get("owed"):
            # Taken while learner rounds were put off after a decision (older servers did so): this
            # engine learns each decision whole, so it cannot go on from there; replay the log instead.
            raise ValueError("the snapshot was taken with learner rounds owed: replay the log instead")
        self.env.set_state(snapshot["env"])
        self.learner.load_state_dict(snapshot["learner"])
        self._obs = np.asarray(snapshot["obs"], dtype=np.float32)
        self.step_index = int(snapshot["step"])
        self._interventions = int(tally["interventions"])
        self._proposed = [int(v) for v in tally["proposed"]]
        self._pending = None
        self._forget = []

    # -- forgetting ----------------------------------------------------------------------------

    @property
    def forgets(self) -> bool:
        """Whether an excluded step can be taken back from the learner (it learnt, and can forget)."""
        return self.condition is not Condition.AUTONOMOUS and isinstance(self.learner, Forgets)

    @property
    def forgetting(self) -> tuple[int, ...]:
        """The steps queued to be forgotten before the next decision's learning."""
        return tuple(step for step, _obs, _action in self._forget)

    def exclude(self, record: StepRecord) -> bool:
        """Queue a decided step to be forgotten before the next decision's learning; whether it can be.

        The learner forgets at the next :meth:`decide`, just before it learns, the queued steps in
        step order: the pending proposal (already shown) is the one it made before, and a replay
        that queues the same steps before the same step gets the same learner, bit for bit.
        """
        if record.step >= self.step_index:
            raise ValueError(
                f"step {record.step} has not run yet (the interaction is at step {self.step_index})"
            )
        if not self.forgets:
            return False
        obs = np.asarray(record.state, dtype=np.float32)
        self._forget.append((record.step, obs, int(record.executed_action)))
        return True

    def _apply_forgetting(self) -> None:
        learner = self.learner
        if self._forget and isinstance(learner, Forgets):
            for _step, obs, action in sorted(self._forget, key=lambda item: item[0]):
                learner.forget(obs, action)
        self._forget = []

    # -- the step ----------------------------------------------------------------------------

    def propose(self) -> Proposal:
        """Observe and propose; the same proposal until it is decided."""
        if self._pending is None:
            self._pending = self.learner.propose(self.observation)
        return self._pending

    def decide(self, answer: int | Decision | None) -> StepRecord:
        """Apply the supervisor's answer to the pending proposal: execute, learn, record."""
        proposal = self.propose()
        obs = self.observation
        decision = _normalise(answer)
        proposed = Action(int(proposal.action))
        wanted = None if decision.action is None else Action(decision.action)
        kind: DecisionKind
        if self.condition is Condition.WIZARD:
            if wanted is None:
                raise ValueError("a wizard step needs the operator's action: nothing was proposed")
            kind, executed, intervened = DecisionKind.CHOSEN, wanted, True
        elif self.condition is Condition.SUPERVISED:
            if wanted is None:
                kind, executed = DecisionKind.TIMED_OUT, proposed
            elif wanted == proposed:
                kind, executed = DecisionKind.ACCEPTED, proposed
            else:
                kind, executed = DecisionKind.OVERRIDDEN, wanted
            intervened = executed != proposed
        else:
            kind, executed = DecisionKind.AUTONOMOUS, proposed
            intervened = wanted is not None and wanted != proposed

        next_obs, reward, terminated, truncated, _info = self.env.step(int(executed))
        self._apply_forgetting()
        if self.condition is not Condition.AUTONOMOUS:
            self.learner.learn(obs, int(executed))
        self._interventions += int(intervened)
        self._proposed[proposed] += 1

        record = StepRecord(
            step=self.step_index,
            state=_as_state(obs),
            proposed_action=proposed,
            scores=tuple(float(s) for s in proposal.scores),
            confidence=float(proposal.confidence),
            decision=kind,
            supervisor_action=wanted,
            executed_action=executed,
            intervened=bool(intervened),
            state_after=_as_state(next_obs),
            reward=float(reward),
            response_time_ms=decision.response_time_ms,
            interventions=self._interventions,
            proposed_counts=tuple(self._proposed),
        )
        self.step_index += 1
        self._pending = None
        if terminated or truncated:
            next_obs, _info = self.env.reset()
        self._obs = np.asarray(next_obs, dtype=np.float32)
        return record

    def step(self, supervisor: Supervisor | None) -> StepRecord:
        """One full step with a supervisor callable (``None``: nobody is asked)."""
        proposal = self.propose()
        answer = supervisor(self.observation, int(proposal.action)) if supervisor is not None else None
        if supervisor is None and self.condition in (Condition.SUPERVISED, Condition.WIZARD):
            raise ValueError(f"the {self.condition} condition needs a supervisor")
        return self.decide(answer)

    def replay(self, record: StepRecord) -> StepRecord:
        """Re-apply a logged step (resume from the decision log); fails loudly on any divergence."""
        if record.step != self.step_index:
            raise ValueError(f"replaying step {record.step} but the interaction is at step {self.step_index}")
        proposal = self.propose()
        if int(proposal.action) != record.proposed_action:
            raise ValueError(
                f"replay diverged at step {record.step}: the learner now proposes {proposal.action}, "
                f"the log says {record.proposed_action}"
            )
        answer: int | None
        if record.decision == DecisionKind.TIMED_OUT:
            answer = None
        elif record.decision == DecisionKind.AUTONOMOUS:
            answer = record.supervisor_action
        else:
            answer = record.executed_action
        replayed = self.decide(Decision(answer, record.response_time_ms))
        if replayed.executed_action != record.executed_action:
            raise ValueError(f"replay diverged at step {record.step}: executed action differs from the log")
        return replayed


def iterate(
    env: Any,
    learner: Learner,
    supervisor: Supervisor | None,
    steps: int,
    seed: int | None,
    condition: Condition | str = Condition.SUPERVISED,
) -> Iterator[StepRecord]:
    """The records of a fresh interaction, one at a time (for progress bars and streaming)."""
    if steps <= 0:
        raise ValueError(f"steps must be positive, got {steps}")
    interaction = Interaction(env, learner, condition=condition)
    interaction.reset(seed=seed)
    for _ in range(steps):
        yield interaction.step(supervisor)


def run(
    env: Any,
    learner: Learner,
    supervisor: Supervisor | None,
    steps: int,
    seed: int | None,
    condition: Condition | str = Condition.SUPERVISED,
) -> list[StepRecord]:
    """Run a fresh interaction for ``steps`` steps; ``seed`` seeds the environment's reset.

    Works with any Gymnasium env whose observation is 3 values and whose actions are
    ``Discrete(3)``. The learner and the supervisor carry their own seeds.
    """
    return list(iterate(env, learner, supervisor, steps, seed, condition))
