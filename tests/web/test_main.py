"""create_app: cheap and side-effect free until the lifespan runs."""

from __future__ import annotations

from pathlib import Path

from app.config import Settings
from app.main import create_app
from tests.web.conftest import TestClient


def test_creating_the_app_touches_no_database(tmp_path: Path) -> None:
    db = tmp_path / "sub" / "app.db"
    app = create_app(Settings(database_url=f"sqlite:///{db}"))
    assert not db.exists() and not db.parent.exists()
    with TestClient(app) as client:
        assert client.get("/api/sessions").json() == []
        assert db.exists()  # the lifespan opened it and applied the migrations
    assert app.state.services is None


def test_two_apps_share_nothing(tmp_path: Path) -> None:
    a = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'a.db'}"))
    b = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'b.db'}"))
    with TestClient(a) as ca, TestClient(b) as cb:
        ca.post("/api/sessions", json={"learner": "random"})
        assert len(ca.get("/api/sessions").json()) == 1
        assert cb.get("/api/sessions").json() == []
