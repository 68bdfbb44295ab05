"""The ``/progress`` page: a trainee's figures across sessions (``GET /api/progress``'s, in a page).

A signed-in trainee sees their own; a researcher (``read_all``) may pick any person. The page
draws the figures as server-rendered SVG (two small charts) above the table that holds them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from fastapi import APIRouter, Depends, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse

from app.domain import Permission, Role
from app.sessions.progress import SessionProgress, progress
from app.web.api.progress import Username, whose
from app.web.auth import UserDep, allow, page_user
from app.web.deps import StoreDep, TemplatesDep
from app.web.views import View, show

router = APIRouter(include_in_schema=False, dependencies=[Depends(page_user), allow(Permission.SUPERVISE)])


WIDTH, HEIGHT, PAD = 640, 180, 36


@dataclass(frozen=True, slots=True)
class Line:
    """One series of a chart, as SVG points and labelled dots."""

    name: str
    css: str
    points: str
    dots: list[tuple[float, float, str]]


def _line(name: str, css: str, values: list[float | None], top: float, unit: str) -> Line:
    n = len(values)
    dots = []
    for i, v in enumerate(values):
        if v is None:
            continue
        x = PAD + (WIDTH - 2 * PAD) * (i / (n - 1) if n > 1 else 0.5)
        y = HEIGHT - PAD - (HEIGHT - 2 * PAD) * min(v / top, 1.0)
        dots.append((round(x, 1), round(y, 1), f"session {i + 1}: {v:.0f}{unit}"))
    return Line(name, css, " ".join(f"{x},{y}" for x, y, _ in dots), dots)


@dataclass(frozen=True, slots=True)
class Chart:
    """One small chart of the page: its title, the top of its scale, its series."""

    title: str
    top: str
    """The scale's top, as its label reads (its bottom is 0)."""
    lines: list[Line]


def charts(rows: list[SessionProgress]) -> list[Chart]:
    """The page's two charts: agreement and interventions (0–100), and the response time."""
    slowest = max((r.median_response_ms or 0 for r in rows), default=0) or 1000.0
    agreement: list[float | None] = [100 * r.agreement for r in rows]
    interventions: list[float | None] = [r.interventions_per_100 for r in rows]
    response = [r.median_response_ms for r in rows]
    both = [
        _line("agreement (%)", "agreement", agreement, 100, " %"),
        _line("interventions per 100 steps", "interventions", interventions, 100, ""),
    ]
    return [
        Chart("Agreement with the expert and interventions, per session", "100", both),
        Chart(
            "Median response time, per session",
            f"{slowest:.0f} ms",
            [_line("median response (ms)", "response", response, slowest, " ms")],
        ),
    ]


@dataclass(frozen=True, slots=True)
class ProgressPage(View):
    """A person's sessions: two charts above the table that holds the same figures."""

    template: ClassVar[str] = "progress.html"
    name: str
    """Whose progress it is."""
    rows: list[SessionProgress]
    charts: list[Chart]
    people: list[str]
    """Whom a researcher may pick (empty for a trainee: they see their own)."""
    w: int = WIDTH
    h: int = HEIGHT
    pad: int = PAD
    """The charts' size and margin (SVG units)."""


@router.get("/progress", response_class=HTMLResponse)
async def progress_page(
    request: Request, store: StoreDep, principal: UserDep, templates: TemplatesDep, user: Username = None
) -> Response:
    """Your progress across sessions (a researcher can pick any trainee)."""
    name = await run_in_threadpool(whose, store, principal, user)
    rows = await run_in_threadpool(progress, store, name)
    people: list[str] = []
    if principal.may(Permission.READ_ALL):
        users = await run_in_threadpool(store.accounts.users)
        people = [u.username for u in users if u.role is Role.TRAINEE or u.username == name]
    return show(request, templates, ProgressPage(name, rows, charts(rows), people))
