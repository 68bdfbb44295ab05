"""``sparc users`` and ``sparc tokens``: the contract scripts rely on; each migrates the database first."""

from __future__ import annotations

import io
import time
from pathlib import Path

import pytest

from app.accounts import AccountService
from app.cli import main
from app.store import Store, open_database
from app.store.database import head_revision


def _store(url: str) -> Store:
    db = open_database(url)
    db.upgrade()
    return Store(db)


def test_add_list_remove_and_tokens(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    url = f"sqlite:///{tmp_path / 'fresh' / 'sparc.db'}"  # no database yet: the command makes it
    monkeypatch.setattr("sys.stdin", io.StringIO("a good long password\n"))
    assert main(["users", "add", "Ada", "--role", "researcher", "--password-stdin", "--db", url]) == 0
    assert "added ada (researcher, password set)" in capsys.readouterr().out
    assert main(["users", "add", "script", "--db", url]) == 0  # the default role, tokens only
    assert main(["tokens", "create", "script", "--label", "nightly run", "--db", url]) == 0
    captured = capsys.readouterr()
    token = captured.out.strip().splitlines()[-1]
    assert captured.out.strip().endswith(token) and token.startswith("sparc_") and " " not in token
    token_id = captured.err.split()[1]
    store = _store(url)
    try:
        assert store.db.current_revision() == head_revision()
        user = AccountService(store, now=time.time).user_for_token(token)
        assert user is not None and user.username == "script"
        assert AccountService(store, now=time.time).sign_in("ada", "a good long password", client="x")
    finally:
        store.close()
    assert main(["users", "list", "--db", url]) == 0
    listing = capsys.readouterr().out
    assert "ada" in listing and "researcher" in listing and "script" in listing and token not in listing
    assert main(["tokens", "list", "--db", url]) == 0
    assert token_id in capsys.readouterr().out
    assert main(["tokens", "revoke", token_id, "--db", url]) == 0
    store = _store(url)
    try:
        assert AccountService(store, now=time.time).user_for_token(token) is None
    finally:
        store.close()
    assert main(["users", "remove", "script", "--db", url]) == 0
    assert "removed script" in capsys.readouterr().out
    assert main(["users", "list", "--db", url]) == 0
    assert "script" not in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "stdin", "message"),
    [
        (["users", "add", "ada", "--role", "boss"], "", "unknown role 'boss'"),
        (["users", "add", "ada", "--password-stdin"], "", "stdin is empty"),
        (["users", "add", "ada", "--password-stdin"], "short\n", "at least 8"),
        (["users", "add", "two words"], "", "a username is"),
        (["users", "remove", "nobody"], "", "no user named 'nobody'"),
        (["tokens", "create", "nobody"], "", "no user named 'nobody'"),
        (["tokens", "revoke", "ffffffff"], "", "no token with id"),
        (["users", "password", "nobody", "--password-stdin"], "a good long password\n", "no user named"),
        (["users", "password", "nobody"], "", "never an argument"),
    ],
)
def test_bad_input_is_one_line_and_changes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch, argv: list[str], stdin: str, message: str
) -> None:
    url = f"sqlite:///{tmp_path / 'sparc.db'}"
    monkeypatch.setattr("sys.stdin", io.StringIO(stdin))
    assert main([*argv, "--db", url]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and "\n" not in err
    store = _store(url)
    try:
        assert store.accounts.users() == [] and store.accounts.tokens() == []
    finally:
        store.close()


def test_an_admin_sets_a_password_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    url = f"sqlite:///{tmp_path / 'sparc.db'}"
    monkeypatch.setattr("sys.stdin", io.StringIO("a good long password\n"))
    assert main(["users", "add", "ada", "--password-stdin", "--db", url]) == 0
    store = _store(url)
    try:
        signed = AccountService(store, now=time.time).sign_in("ada", "a good long password", client="x")
    finally:
        store.close()
    monkeypatch.setattr("sys.stdin", io.StringIO("forgotten, so reset\n"))
    assert main(["users", "password", "Ada", "--password-stdin", "--db", url]) == 0
    assert "password of ada set" in capsys.readouterr().out
    store = _store(url)
    accounts = AccountService(store, now=time.time)
    try:
        assert accounts.web_session(signed.cookie) is None  # her browsers are signed out
        assert accounts.sign_in("ada", "forgotten, so reset", client="x").cookie
    finally:
        accounts.close()
        store.close()


def test_simulate_refuses_absurd_bounds(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--steps", str(10**23)]) == 2
    err = capsys.readouterr().err
    assert "--steps" in err and "1000000" in err
    assert main(["simulate", "--seeds", str(10**9)]) == 2


def test_commands_migrate_an_old_database_first(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    old = open_database(url)
    old.upgrade("0001")  # a database from before accounts
    old.dispose()
    assert main(["db", "check", "--db", url]) == 2  # a check only looks
    assert "sparc db upgrade" in capsys.readouterr().err
    main(["export", "--format", "csv", "--out", str(tmp_path / "x.csv"), "--db", url])
    db = open_database(url)
    try:
        assert db.current_revision() == head_revision()
    finally:
        db.dispose()
