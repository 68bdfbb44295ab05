"""Typed dependencies: the long-lived objects the lifespan made, reached from a request."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

from fastapi import Depends, Request
from fastapi.templating import Jinja2Templates

from app.accounts import AccountService
from app.config import Settings
from app.live.broker import Broker
from app.live.service import LiveService
from app.store import Store
from app.studies.service import StudyService
from app.web.principals import TokenCache


@dataclass(slots=True)
class Services:
    """What the lifespan builds, once per app."""

    settings: Settings
    store: Store
    broker: Broker
    live: LiveService
    accounts: AccountService
    studies: StudyService
    tokens: TokenCache = field(default_factory=TokenCache)
    """API tokens checked lately (:mod:`app.web.principals`)."""


# The dependencies are ``async def``: they only look up attributes, and FastAPI would run a plain
# ``def`` dependency in its thread pool, one thread hop per dependency per request.


def services_of(request: Request) -> Services:
    """The app's services (the lifespan must have run)."""
    return _services(request)


def _services(request: Request) -> Services:
    services: Services | None = getattr(request.app.state, "services", None)
    if services is None:
        raise RuntimeError("the app's lifespan has not run: use TestClient as a context manager")
    return services


async def get_live(request: Request) -> LiveService:
    """The live sessions."""
    return _services(request).live


async def get_settings(request: Request) -> Settings:
    """The app's settings."""
    settings: Settings = request.app.state.settings
    return settings


async def get_store(request: Request) -> Store:
    """The store (the only door to the database)."""
    return _services(request).store


async def get_broker(request: Request) -> Broker:
    """The event broker."""
    return _services(request).broker


async def get_accounts(request: Request) -> AccountService:
    """Users, tokens and browser sessions."""
    return _services(request).accounts


async def get_templates(request: Request) -> Jinja2Templates:
    """The Jinja2 environment (autoescaped)."""
    templates: Jinja2Templates = request.app.state.templates
    return templates


async def get_studies(request: Request) -> StudyService:
    """The studies (``docs/studies.md``)."""
    return _services(request).studies


LiveDep = Annotated[LiveService, Depends(get_live)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
BrokerDep = Annotated[Broker, Depends(get_broker)]
AccountsDep = Annotated[AccountService, Depends(get_accounts)]
TemplatesDep = Annotated[Jinja2Templates, Depends(get_templates)]
StudiesDep = Annotated[StudyService, Depends(get_studies)]
