"""HTML pages (placeholder until the templates land)."""

from __future__ import annotations

from fastapi import APIRouter


def router() -> APIRouter:
    """The page routes."""
    return APIRouter()
