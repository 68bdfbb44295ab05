"""Typed views: a page, or a part of one, is a dataclass whose fields its template prints.

A view names its template (``template``); the template sees the view's fields by their names and
nothing else of it, so what a template may print is declared once, in the view's class, where the
type checker sees it (not in a loose dict of short keys built again wherever the template is used).

A **fragment** is a part of a page that the server also pushes over the page's event stream
(:mod:`app.web.fragments`): besides its template it names its SSE event (``event``), which is the
``sse-swap`` name of its place on the page. A page draws a fragment with the template function
``fragment`` (``{{ fragment(header) }}``), which is the fragment's own :meth:`~View.render`, so the
first paint and the stream print the same thing. Some fragments are not HTML (the charts' JSON, a
sentence for the screen reader): they render themselves without a template.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import ClassVar, Protocol

from fastapi import Request
from fastapi.templating import Jinja2Templates
from jinja2 import Environment, FileSystemLoader, pass_environment
from markupsafe import Markup
from starlette.responses import Response


class View:
    """A dataclass drawn by a template that sees its fields by their names."""

    __slots__ = ()
    template: ClassVar[str]
    """The template's file name in ``templates/``."""

    def context(self) -> dict[str, object]:
        """What the template sees: each field by its name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}  # type: ignore[arg-type]

    def render(self, env: Environment) -> str:
        """The view as its template draws it."""
        return env.get_template(self.template).render(self.context())


class Part(Protocol):
    """Something a page prints in its place: a view, or a fragment that is not HTML."""

    def render(self, env: Environment) -> str:
        """What the page prints in that place."""
        ...


class Fragment(Part, Protocol):
    """A part of a page the server renders, for the first paint and again over the event stream."""

    @property
    def event(self) -> str:
        """The SSE event that carries it (the ``sse-swap`` name of its place on the page)."""
        ...


@pass_environment
def fragment(env: Environment, part: Part) -> Markup:
    """A part as the page prints it (the template function ``{{ fragment(part) }}``).

    It is drawn on its own, as the stream draws it: its template sees the part's fields only, not
    the page's (no signed-in user, no CSRF token: a form that needs one is the page's).
    """
    return Markup(part.render(env))


def environment(directory: Path) -> Environment:
    """The templates' environment: autoescaped, with the ``fragment`` function."""
    env = Environment(loader=FileSystemLoader(directory), autoescape=True)
    env.globals["fragment"] = fragment
    return env


def show(request: Request, templates: Jinja2Templates, view: View, status_code: int = 200) -> Response:
    """A page's answer: the view drawn by its template (with the signed-in user and CSRF token)."""
    return templates.TemplateResponse(request, view.template, view.context(), status_code=status_code)
