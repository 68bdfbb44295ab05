"""``/people``: the admins' page of people — their roles; add, remove, reset a password.

What ``sparc users`` does, through the same service and the same checks (``AccountService``:
names, roles and passwords checked there, the last admin kept), and CSRF as every form. A
participant's account made for a one-time link is shown by its study and code, not by its name.
Admins only (the ``manage_users`` permission); ``docs/security.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Annotated, ClassVar

from fastapi import APIRouter, Depends, Form, Request
from fastapi.responses import HTMLResponse, Response
from fastapi.templating import Jinja2Templates

from app.accounts import AccountService
from app.domain import Permission, Role
from app.store import AccountError
from app.studies.service import StudyService, participant_name
from app.web.auth import UserDep, allow, page_user
from app.web.deps import AccountsDep, StudiesDep, TemplatesDep
from app.web.views import View, show

router = APIRouter(include_in_schema=False, dependencies=[Depends(page_user), allow(Permission.MANAGE_USERS)])


@dataclass(frozen=True, slots=True)
class Person:
    """A user as the page shows them."""

    username: str
    shown: str
    """Their name, or for a participant's link account "P01 · the study's name"."""
    role: str
    has_password: bool
    created_at: datetime
    participant: bool


@dataclass(frozen=True, slots=True)
class PeoplePage(View):
    """Everyone who may sign in, with the forms that change them; ``said`` is the last outcome."""

    template: ClassVar[str] = "people.html"
    people: tuple[Person, ...]
    you: str
    said: str = ""
    problem: str = ""
    roles: tuple[str, ...] = tuple(r.value for r in Role)


def people_page(
    accounts: AccountService, studies: StudyService, you: str, *, said: str = "", problem: str = ""
) -> PeoplePage:
    """Every active user; participants' link accounts by their study and code."""
    by_link: dict[str, str] = {}
    for study in studies.store.studies.studies():
        for p in studies.store.studies.participants(study.id):
            if p.by_link:
                by_link[p.username] = participant_name(p.code, study.name)
    people = tuple(
        Person(
            u.username,
            by_link.get(u.username, u.username),
            u.role.value,
            u.password_hash is not None,
            u.created_at,
            u.username in by_link,
        )
        for u in accounts.accounts.users()
    )
    return PeoplePage(people, you, said, problem)


@dataclass(frozen=True, slots=True)
class Desk:
    """What every route of the page works with, and its one way to answer: the page again."""

    request: Request
    you: str
    accounts: AccountService
    studies: StudyService
    templates: Jinja2Templates

    def answer(self, done: str = "", error: AccountError | None = None, refused: int = 422) -> Response:
        """The page, saying what was done, or why not (``refused``: the status then)."""
        if error is not None:
            page = people_page(self.accounts, self.studies, self.you, problem=f"Not done: {error}.")
            return show(self.request, self.templates, page, status_code=refused)
        return show(
            self.request, self.templates, people_page(self.accounts, self.studies, self.you, said=done)
        )


def desk(
    request: Request, user: UserDep, accounts: AccountsDep, studies: StudiesDep, templates: TemplatesDep
) -> Desk:
    return Desk(request, user.user.username, accounts, studies, templates)


DeskDep = Annotated[Desk, Depends(desk)]


@router.get("/people", response_class=HTMLResponse)
def people_view(desk: DeskDep) -> Response:
    """Everyone who may sign in."""
    return desk.answer()


@router.post("/people", response_class=HTMLResponse)
def add_person(
    desk: DeskDep,
    username: Annotated[str, Form(max_length=200)] = "",
    role: Annotated[str, Form(max_length=40)] = "trainee",
    password: Annotated[str, Form(max_length=1024)] = "",
) -> Response:
    """Add a person (no password: they sign in with tokens only, as ``sparc users add``)."""
    try:
        made = desk.accounts.add_user(username, role, password or None)
    except AccountError as exc:
        return desk.answer(error=exc)
    how = "password set" if password else "no password: tokens only"
    return desk.answer(f"Added {made.username} ({made.role}, {how}).")


@router.post("/people/{username}/password", response_class=HTMLResponse)
def reset_password(
    username: str, desk: DeskDep, password: Annotated[str, Form(max_length=1024)] = ""
) -> Response:
    """Set a person's password (an admin's reset: their browsers are signed out)."""
    try:
        desk.accounts.set_password(username, password)
    except AccountError as exc:
        return desk.answer(error=exc)
    return desk.answer(f"The password of {username} is set; their browsers are signed out.")


@router.post("/people/{username}/remove", response_class=HTMLResponse)
def remove_person(username: str, desk: DeskDep) -> Response:
    """Remove a person: tokens revoked, browsers signed out; their sessions and decisions stay."""
    name = username.strip().lower()  # as sparc users remove reads it
    try:
        desk.accounts.accounts.remove_user(name)
    except AccountError as exc:  # the last admin, or nobody of that name: a conflict with what is
        return desk.answer(error=exc, refused=409)
    return desk.answer(f"Removed {name} (the name is not reused); their sessions and decisions stay.")
