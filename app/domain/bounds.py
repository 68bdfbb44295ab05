"""The bounded types every layer checks a value with, declared once as pydantic metadata.

A setting's type says its bound (``Share`` is a number in [0, 1]); the same ``Annotated`` type
checks a :class:`~app.domain.SessionSpec` in Python, a request's JSON body, a form's text and a
study file, and writes the bound into the API's JSON Schema, so what the server applies and what
the schema says are one thing. pydantic is the one checker: the domain holds its metadata, not
its models (``docs/architecture.md``).

Numbers and flags are strict (``Strict()`` in their type): ``"7"`` and ``true`` are not numbers,
``1`` and ``"yes"`` are not flags, ``7.0`` is not an integer, ``NaN`` and ``Infinity`` are refused;
a form's text is read as its field's type says (pydantic's strings mode). Only a study file's
counts take a whole number written ``7.0`` (:data:`WHOLE`), as they always have.
"""

from __future__ import annotations

from enum import Enum
from typing import Annotated, Any

from pydantic import AfterValidator, BeforeValidator, Field, Strict, ValidationError, WithJsonSchema

from app.domain.vocabulary import (
    COUNTDOWN_MAX_S,
    COUNTDOWN_MIN_S,
    NAME_MAX,
    PAPER_CHILDREN,
    REASON_MAX,
    TLX_MAX,
    TLX_MIN,
    ProfileName,
)

#: The characters ``str.strip()`` takes off (every one for which ``str.isspace()`` is true),
#: as a regular expression's class; the three engines that read a schema's ``pattern`` (Python's,
#: pydantic's and ECMAScript's) disagree on what ``\s`` is, so the class names them one by one.
SPACES = r"\t-\r\x1c-\x20\x85\xa0\u1680\u2000-\u200a\u2028\u2029\u202f\u205f\u3000"
#: A text with at least one character that is not a space: what is left after ``strip()`` is not empty.
NOT_BLANK = f"[^{SPACES}]"


def _whole(value: Any) -> Any:
    # JSON has one kind of number: 7.0 is the integer 7 (so JSON Schema says), 7.5 is not.
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


WHOLE = BeforeValidator(_whole)
"""Put last in an integer's ``Annotated`` (after its bounds): ``7.0`` is taken as ``7`` (a study
file's counts; a session's settings and the NASA-TLX's answers are strict integers)."""


def _paper_child(value: ProfileName) -> ProfileName:
    if value not in PAPER_CHILDREN:
        raise ValueError(f"must be one of the paper's children: {', '.join(PAPER_CHILDREN)}")
    return value


Flag = Annotated[bool, Strict()]
"""True or false (not ``1``, not ``"yes"``)."""
Share = Annotated[float, Strict(), Field(ge=0.0, le=1.0, allow_inf_nan=False)]
"""A number in [0, 1]: a threshold, a confidence, a rate."""
Seconds = Annotated[float, Strict(), Field(ge=COUNTDOWN_MIN_S, le=COUNTDOWN_MAX_S, allow_inf_nan=False)]
"""A countdown's window, in seconds."""
Name = Annotated[str, Field(min_length=1, max_length=NAME_MAX, pattern=NOT_BLANK)]
"""A name people read: 1 to ``NAME_MAX`` characters, not all spaces."""
Reason = Annotated[str, Field(min_length=1, max_length=REASON_MAX, pattern=NOT_BLANK)]
"""Why a person did something, in their words: 1 to ``REASON_MAX`` characters, not all spaces."""
PaperChild = Annotated[
    ProfileName,
    AfterValidator(_paper_child),
    WithJsonSchema({"type": "string", "enum": [p.value for p in PAPER_CHILDREN]}),
]
"""One of the paper's children by name (``high``, ``asymmetric``, ``low``; not ``custom``)."""
TlxScale = Annotated[int, Strict(), Field(ge=TLX_MIN, le=TLX_MAX)]
"""One NASA-TLX subscale's answer: a whole number from 0 to 100."""


def first_problem(exc: ValidationError) -> str:
    """The first thing a check found wrong, as a sentence that starts with the setting's name:
    ``"guard.window must be greater than or equal to 1, got 0"``."""
    error = exc.errors(include_url=False)[0]
    given = error.get("input")
    given = given.value if isinstance(given, Enum) else given
    where = ".".join(str(part) for part in error["loc"]) or "the value"
    message = error["msg"].removeprefix("Value error, ")
    if error["type"] == "string_pattern_mismatch" and error.get("ctx", {}).get("pattern") == NOT_BLANK:
        message = "must have a character that is not a space"
    elif message.startswith("Input should "):
        message = "must " + message.removeprefix("Input should ")
    elif not message.startswith("must "):
        message = message[:1].lower() + message[1:]
        return f"{where}: {message}, got {given!r}"
    return f"{where} {message}, got {given!r}"
