"""``sparc users add | list | password | remove``: the people who may sign in, their roles, passwords.

Each command migrates the database first (creating it if need be), so it works on a fresh one.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Annotated

import typer

from app.cli.db import DbOption, open_store
from app.cli.errors import fail

if TYPE_CHECKING:
    from app.accounts import AccountService

ROLES = "trainee|researcher|admin"


@contextlib.contextmanager
def accounts_of(db: str | None) -> Iterator[AccountService]:
    """The accounts of the database (migrated first); an account error becomes one line, exit 2."""
    import time

    from app.accounts import AccountService
    from app.store import StoreError

    store = open_store(db, create=True)
    try:
        yield AccountService(store, now=time.time)
    except StoreError as exc:
        raise fail(str(exc)) from None
    finally:
        store.close()


def read_password_line() -> str:
    """One line from stdin, without its line ending (the password; never echoed, never an argument)."""
    line = sys.stdin.readline()
    if not line:
        raise fail("--password-stdin: stdin is empty (pipe the password in, one line)")
    return line.rstrip("\r\n")


def add(
    username: Annotated[str, typer.Argument(help="lower-case letters, digits, '.', '_', '-'")],
    role: Annotated[str, typer.Option("--role", help=ROLES)] = "trainee",
    password_stdin: Annotated[
        bool, typer.Option("--password-stdin", help="read the password from one line of stdin")
    ] = False,
    db: DbOption = None,
) -> None:
    """Add a user; without --password-stdin it signs in with tokens only (a script's account)."""
    password = read_password_line() if password_stdin else None
    with accounts_of(db) as accounts:
        user = accounts.add_user(username, role, password)
    how = "password set" if password is not None else "no password: tokens only"
    typer.echo(f"added {user.username} ({user.role}, {how})")


def list_(db: DbOption = None) -> None:
    """The users: name, role, whether they have a password, live tokens, since when."""
    with accounts_of(db) as accounts:
        users = accounts.accounts.users()
        tokens = accounts.accounts.tokens()
    live = {u.username: 0 for u in users}
    for t in tokens:
        if t.revoked_at is None and t.username in live:
            live[t.username] += 1
    typer.echo(f"{'username':<24} {'role':<10} {'password':<8} {'tokens':>6}  created")
    for u in users:
        has = "yes" if u.password_hash else "no"
        since = f"{u.created_at:%Y-%m-%d %H:%M}"
        typer.echo(f"{u.username:<24} {u.role:<10} {has:<8} {live[u.username]:>6}  {since}")


def password(
    username: str,
    password_stdin: Annotated[
        bool, typer.Option("--password-stdin", help="read the new password from one line of stdin")
    ] = False,
    db: DbOption = None,
) -> None:
    """Set a user's password (an admin's reset: no current password asked); their browsers are
    signed out. People change their own on the password page, with the current one."""
    if not password_stdin:
        raise fail("the new password comes from stdin, never an argument: pipe it in with --password-stdin")
    new = read_password_line()
    name = username.strip().lower()
    with accounts_of(db) as accounts:
        accounts.set_password(name, new)
    typer.echo(f"password of {name} set; their browsers are signed out")


def remove(username: str, db: DbOption = None) -> None:
    """Remove a user: tokens revoked, browsers signed out; their sessions and decisions stay."""
    name = username.strip().lower()
    with accounts_of(db) as accounts:
        accounts.accounts.remove_user(name)
    typer.echo(f"removed {name} (the name is not reused)")


def add_group(cli: typer.Typer, name: str, help: str, commands: dict[str, Callable[..., None]]) -> None:
    """Add ``sparc NAME`` with its commands."""
    group = typer.Typer(help=help, no_args_is_help=True)
    for command, function in commands.items():
        group.command(command)(function)
    cli.add_typer(group, name=name)


def register(cli: typer.Typer) -> None:
    """Add ``sparc users``."""
    add_group(
        cli,
        "users",
        "People: add, list and remove users, set a password.",
        {"add": add, "list": list_, "password": password, "remove": remove},
    )
