"""Who is there: the pages of each session that are open and visible, and the API clients that follow it.

The server cannot see a person; it sees what their browser and their scripts do. Three things say
someone is there for a session (``docs/supervision.md``, "Nothing runs unattended"):

- a **page** of the session is open (its event stream, ``/sessions/{id}/stream?view=…``, is
  connected) and **visible** (the page reports ``hidden`` and ``visible`` as the browser tells it);
- an **API client** holds the session's JSON event stream (``/api/sessions/{id}/events``);
- an API client **fetched the pending proposal** (``GET …/proposal``, or a decision's answer,
  which carries the next one);
- whoever **created or resumed** the session, for the proposal it starts with, while no page of
  the session is open (a page that opens says for itself whether it is visible).

Plain Python behind one lock; the web layer tells it what opens and closes, the live service asks
it at a deadline (:class:`Unattended`) and when it records a step (``watched``). It knows only
this process's streams: with several server processes, a session is driven by the process whose
lease it holds, and its pages' streams may be on another one (``docs/scaling.md``).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

from app.live.policies import Policy
from app.live.session import LiveSession


@dataclass(slots=True)
class _Seen:
    """One session's followers."""

    pages: dict[str, int] = field(default_factory=dict)
    """Open streams per page view (a reconnecting page may briefly hold two)."""
    hidden: set[str] = field(default_factory=set)
    """The open views whose page said it is hidden."""
    followers: int = 0
    """Open JSON event streams."""
    fetched: str | None = None
    """The last proposal an API client was handed."""
    started: str | None = None
    """The proposal a session was created or resumed with: whoever did it is there for it, until a
    page of the session says more (then the page rules)."""
    paged: bool = False
    """A page of the session has been open (since this process started)."""


class Presence:
    """Which pages and clients are there, per session; thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._seen: dict[str, _Seen] = {}

    def page_opened(self, session_id: str, view: str) -> None:
        """A page's stream connected (visible until it says otherwise)."""
        with self._lock:
            seen = self._seen.setdefault(session_id, _Seen())
            seen.pages[view] = seen.pages.get(view, 0) + 1
            seen.paged = True

    def page_closed(self, session_id: str, view: str) -> None:
        """A page's stream ended (the tab closed, reloaded, or lost its connection)."""
        with self._lock:
            seen = self._seen.get(session_id)
            if seen is None or view not in seen.pages:
                return
            seen.pages[view] -= 1
            if seen.pages[view] <= 0:
                del seen.pages[view]
                seen.hidden.discard(view)

    def page_visible(self, session_id: str, view: str, visible: bool) -> bool:
        """An open page says it is visible or hidden; ``False`` if no such page is open."""
        with self._lock:
            seen = self._seen.get(session_id)
            if seen is None or view not in seen.pages:
                return False
            if visible:
                seen.hidden.discard(view)
            else:
                seen.hidden.add(view)
            return True

    def follower_opened(self, session_id: str) -> None:
        """An API client's event stream connected."""
        with self._lock:
            self._seen.setdefault(session_id, _Seen()).followers += 1

    def follower_closed(self, session_id: str) -> None:
        """An API client's event stream ended."""
        with self._lock:
            seen = self._seen.get(session_id)
            if seen is not None and seen.followers > 0:
                seen.followers -= 1

    def fetched(self, session_id: str, proposal_id: str) -> None:
        """An API client was handed this proposal."""
        with self._lock:
            self._seen.setdefault(session_id, _Seen()).fetched = proposal_id

    def started(self, session_id: str, proposal_id: str) -> None:
        """Someone created or resumed the session with this proposal pending."""
        with self._lock:
            self._seen.setdefault(session_id, _Seen()).started = proposal_id

    def watched(self, session_id: str) -> bool | None:
        """A page of the session is open and visible; ``None`` when no page of it has been open."""
        with self._lock:
            seen = self._seen.get(session_id)
            if seen is None or not seen.paged:
                return None
            return any(view not in seen.hidden for view in seen.pages)

    def attended(self, session_id: str, proposal_id: str) -> bool:
        """Someone is there for this proposal: a visible page, an API stream, or a client fetched it."""
        with self._lock:
            seen = self._seen.get(session_id)
            if seen is None:
                return False
            visible = any(view not in seen.hidden for view in seen.pages)
            starter = seen.started == proposal_id and not seen.pages
            return visible or seen.followers > 0 or seen.fetched == proposal_id or starter

    def forget(self, session_id: str) -> None:
        """Drop what is known of an ended session whose streams have all closed."""
        with self._lock:
            seen = self._seen.get(session_id)
            if seen is not None and not seen.pages and not seen.followers:
                del self._seen[session_id]


class Unattended(Policy):
    """Nothing runs unattended: at a deadline with nobody there (:meth:`Presence.attended`), the
    session pauses instead of running the proposal, and says so (a notice, ``docs/supervision.md``)."""

    def __init__(self, presence: Presence) -> None:
        self.presence = presence

    def at_deadline(self, live: LiveSession) -> bool:
        """Run the proposal only if someone is there for it."""
        proposal = live.proposal
        if proposal is None or self.presence.attended(live.id, proposal.proposal_id):
            return True
        live.guard.unattended(proposal.step)
        return False

    def dropped(self, session_id: str) -> None:
        """Forget the session once nothing follows it."""
        self.presence.forget(session_id)
