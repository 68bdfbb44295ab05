"""The learner's deferred regular rounds: run after a decision's response, off its critical path.

A decision's response waits only for what the next proposal needs (``docs/scaling.md``): the
surprise updates run before the next proposal (unless the tree makes it: then they wait too);
what the decision owes runs here, on a worker thread, under the session's lock, once the next
proposal is made and committed. If the next decision comes first,
:meth:`~app.engine.Interaction.decide` runs the owed round itself before anything else: the order
of updates is the same either way (a pure function of the log), so resume stays bit-exact and a
proposal is at most one regular round behind.
"""

from __future__ import annotations

import contextlib
import logging
from concurrent.futures import Executor
from typing import Protocol

from app.engine import Interaction

log = logging.getLogger(__name__)


class HasInteraction(Protocol):
    """A live session (anything with its lock and its interaction)."""

    @property
    def lock(self) -> contextlib.AbstractContextManager[object]: ...

    @property
    def interaction(self) -> Interaction: ...


def settle(live: HasInteraction) -> int:
    """Run the regular updates the session's last decision owes (under its lock); how many ran."""
    try:
        with live.lock:
            return live.interaction.settle()
    except Exception:  # a broken learner must not take the worker down; the next decision retries
        log.exception("deferred learning round failed")
        return 0


def settle_later(executor: Executor, live: HasInteraction) -> None:
    """Queue the owed round (if any) on ``executor``: call it after the next proposal is kept."""
    if live.interaction.owes:
        with contextlib.suppress(RuntimeError):  # the executor is shutting down: decide() settles
            executor.submit(settle, live)
