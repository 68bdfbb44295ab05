"""``sparc serve``: apply the migrations, then serve the web app with uvicorn."""

from __future__ import annotations

from typing import Annotated

import typer
from pydantic import ValidationError

from app.cli.errors import fail


def register(cli: typer.Typer) -> None:
    """Add the ``serve`` command."""

    @cli.command()
    def serve(
        host: Annotated[str | None, typer.Option(help="interface (default: SPARC_HOST or 127.0.0.1)")] = None,
        port: Annotated[int | None, typer.Option(help="port (default: SPARC_PORT or 8000)")] = None,
        database_url: Annotated[
            str | None,
            typer.Option("--database-url", help="default: SPARC_DATABASE_URL or sqlite:///./data/sparc.db"),
        ] = None,
        access_log: Annotated[
            bool | None,
            typer.Option("--access-log/--no-access-log", help="a log line per request (default: off)"),
        ] = None,
    ) -> None:
        """Serve SPARC Studio (the live supervision pages and the JSON API) until Ctrl+C."""
        from app.config import Settings
        from app.server import Server, uvicorn_config
        from app.store import StoreError, open_database

        given = (("host", host), ("port", port), ("database_url", database_url), ("access_log", access_log))
        overrides = {k: v for k, v in given if v is not None}
        try:
            settings = Settings(**overrides)  # type: ignore[arg-type]
        except ValidationError as exc:
            first = exc.errors()[0]
            raise fail(f"bad setting {'.'.join(str(x) for x in first['loc'])}: {first['msg']}") from None
        try:
            db = open_database(settings.database_url)
            # Held until the process ends: a second server without leases on this SQLite file
            # refuses to start (app/store/between.py), before it migrates anything.
            claim = db.claim_serving(shared=settings.lease_s is not None)
            db.check_compatible()
            db.upgrade()
            db.dispose()
        except StoreError as exc:
            raise fail(str(exc)) from None
        print(f"SPARC Studio on http://{settings.host}:{settings.port}  (database {settings.database_url})")
        try:
            Server(uvicorn_config(settings, log_level="info"), freeze_heap=settings.freeze_heap).run()
        finally:
            if claim is not None:
                claim.release()
