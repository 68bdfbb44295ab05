"""Every vocabulary of the app, declared once as an enum, and the bounds every layer checks.

The pydantic types of the API, the CHECK constraints of the database and the levels of the export
codebook are all derived from these enums, so that adding an action or a status is one edit here
(and a migration).
"""

from __future__ import annotations

from enum import IntEnum, StrEnum
from typing import Any


class Action(IntEnum):
    """The robot's actions, in the order of the learners' outputs and of ``Discrete(3)``."""

    ENCOURAGEMENT = 0
    WAVING = 1
    PROPOSITION = 2

    @property
    def label(self) -> str:
        """The lower-case name used in the API, the exports and the pages."""
        return self.name.lower()

    @classmethod
    def parse(cls, value: object) -> Action:
        """An action from its index or its name; ``ValueError`` names the valid ones."""
        if isinstance(value, cls):
            return value
        if isinstance(value, int) and not isinstance(value, bool):
            if 0 <= value < len(cls):
                return cls(value)
        elif isinstance(value, str) and value.strip().upper() in cls.__members__:
            return cls[value.strip().upper()]
        raise ValueError(f"unknown action {value!r}: expected one of {', '.join(ACTION_NAMES)}")


ACTION_NAMES: tuple[str, ...] = tuple(a.label for a in Action)
N_ACTIONS = len(Action)

#: The observation's components, in order.
STATE_NAMES: tuple[str, ...] = ("performance", "engagement", "motivation")


class Vocabulary(StrEnum):
    """A closed set of names; ``parse`` refuses an unknown one with a message naming the known."""

    @classmethod
    def values(cls) -> tuple[str, ...]:
        """Every name, in declaration order."""
        return tuple(m.value for m in cls)

    @classmethod
    def parse(cls, value: object, *, what: str | None = None) -> Any:
        """The member named ``value``; ``ValueError`` lists the valid names."""
        if isinstance(value, str) and value in cls._value2member_map_:
            return cls(value)
        label = what or _words(cls.__name__)
        raise ValueError(f"unknown {label} {value!r}: expected one of {', '.join(cls.values())}")


def _words(name: str) -> str:
    # "DecisionKind" -> "decision kind"; the names of things say what they name.
    special = {"LearnerName": "learner", "ProfileName": "child profile"}
    return special.get(name) or "".join(f" {c.lower()}" if c.isupper() else c for c in name).strip()


class Status(Vocabulary):
    """Where a session is: it takes decisions only while running; ending is final."""

    RUNNING = "running"
    PAUSED = "paused"
    ENDED = "ended"


class DecisionKind(Vocabulary):
    """How the executed action came about (``docs/engine.md``).

    - ``accepted``: the supervisor actively confirmed the proposal.
    - ``overridden``: the supervisor chose another action; it ran instead.
    - ``timed_out``: the countdown ran out with no response; the proposal ran (a passive acceptance).
    - ``autonomous``: nobody was asked to decide (conditions ``unsupervised`` and ``autonomous``).
    - ``chosen``: nothing was shown; the operator chose the action (condition ``wizard``).
    """

    ACCEPTED = "accepted"
    OVERRIDDEN = "overridden"
    TIMED_OUT = "timed_out"
    AUTONOMOUS = "autonomous"
    CHOSEN = "chosen"


class StepInput(Vocabulary):
    """How a step's decision reached the server (``docs/supervision.md``, "The record").

    - ``key``: a key on the live page (Space accepts, 1 2 3 choose).
    - ``pointer``: a click or a tap on one of the live page's buttons.
    - ``api``: a request to the JSON API (a script, a notebook, ``SupervisorClient``).
    - ``timer``: nobody answered; the countdown ran out and the proposal ran.
    """

    KEY = "key"
    POINTER = "pointer"
    API = "api"
    TIMER = "timer"


class StateSource(Vocabulary):
    """Where a session's child state comes from (``docs/robots.md``, "Where the state comes from").

    - ``simulated``: the simulated child (``app/sim``), as in training and simulated studies.
    - ``observed``: a real child, as people and sensors see them: an observer's page, the JSON API
      or an MQTT topic send observations, and each proposal is made on the latest one.
    """

    SIMULATED = "simulated"
    OBSERVED = "observed"


class ObservedBy(Vocabulary):
    """Who or what gave the observation a step's proposal was made on (a step's ``state_source``).

    - ``simulated``: the simulated child's own state.
    - ``observer``: a person coding the child on the observer page.
    - ``api``: a request to ``POST /api/sessions/{id}/observations`` (a sensor pipeline, a script).
    - ``mqtt``: a message on the session's ``observation`` topic.
    """

    SIMULATED = "simulated"
    OBSERVER = "observer"
    API = "api"
    MQTT = "mqtt"


class RobotKind(Vocabulary):
    """Where the executed action goes (``docs/robots.md``).

    - ``simulated``: into the simulated child only; the next proposal follows at once.
    - ``mqtt``: published to a robot over MQTT; the next proposal waits for its ``done``.
    - ``operator``: the page tells a person to perform it; the next proposal waits for their "Done".
    """

    SIMULATED = "simulated"
    MQTT = "mqtt"
    OPERATOR = "operator"


class RobotStatus(Vocabulary):
    """How the robot answered a step's action (a step's ``robot_status``; empty: no robot, or it
    has not answered yet).

    - ``done``: it performed the action.
    - ``failed``: it could not (its ``detail`` says why, in the session's notice).
    - ``timeout``: no answer within the session's ``robot.robot_timeout_s``; the session paused.
    - ``stopped``: the emergency stop came while the action was being performed.
    """

    DONE = "done"
    FAILED = "failed"
    TIMEOUT = "timeout"
    STOPPED = "stopped"


#: The inputs a page may report for its own decisions (the rest are the server's to set).
PAGE_INPUTS: tuple[StepInput, ...] = (StepInput.KEY, StepInput.POINTER)


class DecisionQuality(Vocabulary):
    """A step's decision against the expert's choice (coaching; ``app/sessions/coaching.py``)."""

    RIGHT = "right"
    ACCEPTED_WRONG = "accepted_wrong"
    OVERRODE_RIGHT = "overrode_right"
    CHOSE_WRONG = "chose_wrong"


class Condition(Vocabulary):
    """Whose action runs and whether the learner learns (``docs/engine.md``)."""

    SUPERVISED = "supervised"
    UNSUPERVISED = "unsupervised"
    AUTONOMOUS = "autonomous"
    WIZARD = "wizard"
    """Wizard-of-Oz: nothing is proposed, the operator chooses every action and the learner
    watches (learns from the demonstrations); every step is an intervention."""


class SupervisorKind(Vocabulary):
    """Who decides: a ``person`` on the page, a ``script`` (CLI, simulation) or an ``api`` client."""

    PERSON = "person"
    SCRIPT = "script"
    API = "api"


class LearnerName(Vocabulary):
    """The learners ``app.learner.make_learner`` builds."""

    SPARC = "sparc"
    PAPER = "paper"
    RANDOM = "random"
    KNN = "knn"
    LOGREG = "logreg"
    GP = "gp"


class CountdownPolicy(Vocabulary):
    """How long each proposal's window is: ``fixed`` (``countdown_s``) or ``scaled`` (growing as
    the confidence falls, from ``countdown_min_s`` to ``countdown_max_s``; ``docs/supervision.md``)."""

    FIXED = "fixed"
    SCALED = "scaled"


class WaitReason(Vocabulary):
    """Why a proposal has no deadline and waits for an explicit decision (``docs/supervision.md``)."""

    NO_COUNTDOWN = "no_countdown"
    """The session has no countdown."""
    UNSURE = "unsure"
    """The learner's confidence is below the session's ``confirm_below``."""
    ASKING = "asking"
    """The attention guard asks for a choice (the refusal rate is high)."""
    WIZARD = "wizard"
    """A Wizard-of-Oz session: nothing is proposed, the operator chooses every action."""


class WarningReason(Vocabulary):
    """Why a proposal carries a warning: what followed the same action in a similar state."""

    OVERRIDDEN = "overridden"
    PERFORMANCE_FELL = "performance fell"


class NoticeKind(Vocabulary):
    """What the attention guard tells the supervisor: the session paused itself (``unsupervised``),
    accepts came faster than a proposal can be read (``rubber_stamps``), or most proposals were
    refused, so the robot asks for a choice (``asking``), or a countdown ran out with nobody there
    (``unattended``); ``docs/supervision.md``."""

    UNSUPERVISED = "unsupervised"
    RUBBER_STAMPS = "rubber_stamps"
    ASKING = "asking"
    UNATTENDED = "unattended"
    """A countdown ran out while no page of the session was open and visible and no API client
    followed it: the session paused instead of running the proposal."""
    STOPPED = "stopped"
    """Someone pressed the emergency stop: the robot was told to stop and the session paused."""
    ROBOT = "robot"
    """The robot did not perform the action (it failed, did not answer in time, or could not be
    reached): the session paused (``docs/robots.md``)."""


class ProfileName(Vocabulary):
    """The paper's three children, and ``custom`` for thresholds of one's own."""

    HIGH = "high"
    ASYMMETRIC = "asymmetric"
    LOW = "low"
    CUSTOM = "custom"


class Role(Vocabulary):
    """What a person may do (``docs/security.md``); each role can do everything the one above can.

    - ``observer``: codes the child of the sessions they are given (the observer page), and
      nothing else: a second person in the room with a real child (``docs/robots.md``).
    - ``trainee``: creates, supervises, reviews and exports their own sessions only.
    - ``researcher``: also reads and exports every session, and uploads models.
    - ``admin``: also manages users and tokens.
    """

    OBSERVER = "observer"
    TRAINEE = "trainee"
    RESEARCHER = "researcher"
    ADMIN = "admin"


class Permission(Vocabulary):
    """What a route needs; :data:`GRANTS` says which role has it."""

    SUPERVISE = "supervise"
    """Create sessions; read, decide on, pause, resume, end and export one's own."""
    READ_ALL = "read_all"
    """Read and export every session (not change another person's)."""
    UPLOAD_MODELS = "upload_models"
    MANAGE_USERS = "manage_users"
    OWN_ACCOUNT = "own_account"
    """Sign out, set one's own password."""
    OBSERVE = "observe"
    """Code the child of a session one owns or is given as its observer (``docs/robots.md``)."""


_EVERYONE = frozenset({Permission.SUPERVISE, Permission.OWN_ACCOUNT, Permission.OBSERVE})
GRANTS: dict[Role, frozenset[Permission]] = {
    Role.OBSERVER: frozenset({Permission.OBSERVE, Permission.OWN_ACCOUNT}),
    Role.TRAINEE: _EVERYONE,
    Role.RESEARCHER: _EVERYONE | {Permission.READ_ALL, Permission.UPLOAD_MODELS},
    Role.ADMIN: frozenset(Permission),
}


#: The paper's children: (motivation threshold, engagement threshold) a proposition needs.
PAPER_CHILDREN: dict[ProfileName, tuple[float, float]] = {
    ProfileName.HIGH: (0.6, 0.6),
    ProfileName.ASYMMETRIC: (0.9, 0.6),
    ProfileName.LOW: (0.9, 0.9),
}

#: The range a countdown may take (seconds); ``None`` means "wait for an explicit decision".
COUNTDOWN_MIN_S = 0.5
COUNTDOWN_MAX_S = 60.0
#: The scaled policy's defaults: the same mean window as a fixed 3 s with ``sparc`` (docs/supervision.md).
SCALED_MIN_S = 2.0
SCALED_MAX_S = 12.0
#: Seeds are stored as 64-bit integers.
SEED_LIMIT = 2**63
#: A name people read (a session's, a study's, a condition's): at most this many characters.
NAME_MAX = 200
#: Why a person took back what the learner learnt from a step: at most this many characters.
REASON_MAX = 500
#: NASA-TLX's six subscales (Hart & Staveland 1988), each 0-100; raw TLX is their mean (Hart 2006).
TLX_SCALES: tuple[str, ...] = ("mental", "physical", "temporal", "performance", "effort", "frustration")
#: A subscale's answer is a whole number in [TLX_MIN, TLX_MAX].
TLX_MIN = 0
TLX_MAX = 100


def sql_in(column: str, vocabulary: type[Vocabulary]) -> str:
    """A CHECK constraint's text: ``column IN ('a', 'b', ...)``."""
    return f"{column} IN ({', '.join(repr(v) for v in vocabulary.values())})"
