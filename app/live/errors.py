"""What can go wrong with a live request; the web layer maps each to an HTTP status."""

from __future__ import annotations


class LiveError(Exception):
    """Base of the live layer's errors; the message says what is wrong, for a person."""


class Conflict(LiveError):
    """The request does not fit the session's current state (HTTP 409); nothing was changed."""


class InvalidRequest(LiveError):
    """The request is malformed: unknown action, value out of range (HTTP 422); nothing was changed."""


class LimitReached(LiveError):
    """Too many running sessions (of one person, or on the server) (HTTP 429); nothing was changed."""


class TooManyStreams(LimitReached):
    """Too many event streams open (of one person, or on one session) (HTTP 429); none was opened."""


class NotOwner(Conflict):
    """Another server process drives the session (its lease has not expired) (HTTP 409)."""


class TooLate(Conflict):
    """The decision came after its proposal's deadline: the proposal runs (HTTP 409); nothing was changed."""
