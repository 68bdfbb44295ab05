"""A new session's settings from what a person or a script asked for: the defaults filled in.

What a request may set is :class:`~app.domain.SessionSpec`'s fields by name, with the child's
three (``profile`` and its two thresholds) given as one, ``child``; their types, bounds and
defaults are the spec's. Only what a new session decides when it is made is said here: its name,
its seed and its countdown when they are not given.
"""

from __future__ import annotations

import secrets
from collections.abc import Mapping
from dataclasses import fields
from datetime import UTC, datetime
from typing import Any

from app.domain import InvalidSpec, ProfileName, SessionSpec

#: The spec's fields a request gives as one, ``child``: a paper child's name, or custom thresholds.
CHILD_FIELDS = ("profile", "motivation_threshold", "engagement_threshold")
#: What a request may set: the spec's fields, the child as one.
REQUEST_SETTINGS: tuple[str, ...] = (
    "child",
    *(f.name for f in fields(SessionSpec) if f.name not in CHILD_FIELDS),
)


def child_fields(child: object) -> dict[str, Any]:
    """The spec's three child fields from a paper child's name (or ``custom``), or from custom
    thresholds: a mapping with ``motivation_threshold`` and ``engagement_threshold``, or a pair."""
    if isinstance(child, str):
        try:
            return {"profile": ProfileName.parse(child)}
        except ValueError as exc:
            raise InvalidSpec(str(exc)) from None
    if isinstance(child, Mapping):
        unknown = sorted(set(child) - set(CHILD_FIELDS[1:]))
        if unknown:
            raise InvalidSpec(f"child: unknown setting {', '.join(map(str, unknown))}")
        child = (child.get("motivation_threshold"), child.get("engagement_threshold"))
    if isinstance(child, tuple | list) and len(child) == 2:
        return {
            "profile": ProfileName.CUSTOM,
            "motivation_threshold": child[0],
            "engagement_threshold": child[1],
        }
    raise InvalidSpec(f"child must be a paper child's name or two thresholds, got {child!r}")


def new_spec(
    *, default_countdown_s: float | None = 3.0, now: datetime | None = None, **settings: Any
) -> SessionSpec:
    """The validated spec of a new session from the settings asked for (``REQUEST_SETTINGS``).

    A setting left out takes the spec's default, except: an omitted (or null) name says the child
    and the time, an omitted (or null) seed is drawn at random (and stored, so the session can be
    rebuilt), and an omitted countdown is ``default_countdown_s`` (the server's; ``None`` given
    is "no countdown"). :class:`~app.domain.InvalidSpec` names the first bad setting.
    """
    unknown = sorted(set(settings) - set(REQUEST_SETTINGS))
    if unknown:
        raise InvalidSpec(
            f"unknown setting {', '.join(unknown)}: expected some of {', '.join(REQUEST_SETTINGS)}"
        )
    values = dict(settings)
    values.update(child_fields(values.pop("child", ProfileName.HIGH)))
    name = values.get("name")
    if name is None or (isinstance(name, str) and not name.strip()):
        when = now or datetime.now(UTC)
        values["name"] = f"{values['profile']} child, {when:%Y-%m-%d %H:%M}"
    elif isinstance(name, str):
        values["name"] = name.strip()
    if values.get("seed") is None:
        values["seed"] = secrets.randbelow(2**31)
    values.setdefault("countdown_s", default_countdown_s)
    return SessionSpec(**values).validate()
