"""HTML pages: home (sessions and the new-session form), live supervision, review."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from pydantic import ValidationError

from app.domain import ACTION_NAMES, STATE_NAMES
from app.learner import LEARNERS
from app.live.errors import InvalidRequest
from app.sim.child import PROFILES
from app.store import SessionNotFound
from app.web.api import spec_from
from app.web.deps import ManagerDep, SettingsDep, TemplatesDep
from app.web.schemas import SessionCreate, session_out, step_out

ACTION_KEYS = {name: str(i + 1) for i, name in enumerate(ACTION_NAMES)}


def _form_body(form: dict[str, str], default_countdown_s: float | None) -> SessionCreate:
    """The API body a new-session form stands for (raises ``ValidationError``)."""
    body: dict[str, Any] = {"supervisor_kind": "person", "learner": form.get("learner") or "sparc"}
    if form.get("name", "").strip():
        body["name"] = form["name"].strip()
    profile = form.get("profile") or "high"
    if profile == "custom":
        body["child"] = {
            "motivation_threshold": form.get("motivation_threshold") or None,
            "engagement_threshold": form.get("engagement_threshold") or None,
        }
    else:
        body["child"] = profile
    if form.get("seed", "").strip():
        body["seed"] = form["seed"].strip()
    if form.get("no_countdown"):
        body["countdown_s"] = None
    elif form.get("countdown_s", "").strip():
        body["countdown_s"] = form["countdown_s"].strip()
    if form.get("pretrained", "").strip():
        body["pretrained"] = form["pretrained"].strip()
    return SessionCreate.model_validate(body)


def _describe(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors():
        where = ".".join(str(x) for x in err["loc"] if not isinstance(x, int))
        parts.append(f"{where}: {err['msg']}" if where else err["msg"])
    return "; ".join(dict.fromkeys(parts))


def router() -> APIRouter:
    """The page routes (``def``: they read the database in worker threads)."""
    r = APIRouter(include_in_schema=False)

    def home_context(request: Request, manager: ManagerDep, settings: SettingsDep) -> dict[str, Any]:
        return {
            "request": request,
            "sessions": [session_out(s) for s in reversed(manager.list_sessions())],
            "profiles": PROFILES,
            "learners": LEARNERS,
            "default_countdown_s": settings.countdown_s,
        }

    @r.get("/", response_class=HTMLResponse)
    def home(
        request: Request, manager: ManagerDep, settings: SettingsDep, templates: TemplatesDep
    ) -> Response:
        ctx = home_context(request, manager, settings)
        return templates.TemplateResponse(request, "home.html", {**ctx, "form": {}, "error": None})

    @r.get("/partials/sessions", response_class=HTMLResponse)
    def sessions_table(request: Request, manager: ManagerDep, templates: TemplatesDep) -> Response:
        sessions = [session_out(s) for s in reversed(manager.list_sessions())]
        return templates.TemplateResponse(request, "_sessions.html", {"sessions": sessions})

    @r.post("/sessions", response_class=HTMLResponse)
    async def create(
        request: Request, manager: ManagerDep, settings: SettingsDep, templates: TemplatesDep
    ) -> Response:
        raw = await request.form()
        form = {k: v for k, v in raw.items() if isinstance(v, str)}
        error: str
        try:
            body = _form_body(form, settings.countdown_s)
            spec = spec_from(body, default_countdown_s=settings.countdown_s)
            info = await run_in_threadpool(manager.create, spec)
        except ValidationError as exc:
            error = _describe(exc)
        except InvalidRequest as exc:
            error = str(exc)
        else:
            return RedirectResponse(f"/sessions/{info.id}", status_code=status.HTTP_303_SEE_OTHER)
        ctx = await run_in_threadpool(home_context, request, manager, settings)
        return templates.TemplateResponse(
            request, "home.html", {**ctx, "form": form, "error": error}, status_code=422
        )

    @r.get("/sessions/{session_id}", response_class=HTMLResponse)
    def session_page(
        request: Request, session_id: str, manager: ManagerDep, settings: SettingsDep, templates: TemplatesDep
    ) -> Response:
        try:
            info = manager.get(session_id)
        except SessionNotFound as exc:
            return templates.TemplateResponse(request, "404.html", {"detail": str(exc)}, status_code=404)
        if info.status == "ended":
            return review_page(request, session_id, manager, templates)
        ctx = {
            "session": session_out(info),
            "actions": ACTION_NAMES,
            "action_keys": ACTION_KEYS,
            "state_names": STATE_NAMES,
        }
        return templates.TemplateResponse(request, "live.html", ctx)

    @r.get("/sessions/{session_id}/review", response_class=HTMLResponse)
    def review_page(
        request: Request, session_id: str, manager: ManagerDep, templates: TemplatesDep
    ) -> Response:
        try:
            info = manager.get(session_id)
        except SessionNotFound as exc:
            return templates.TemplateResponse(request, "404.html", {"detail": str(exc)}, status_code=404)
        steps = [step_out(s) for s in manager.history(session_id)]
        ctx = {
            "session": session_out(info),
            "steps": steps,
            "actions": ACTION_NAMES,
            "accepted": sum(s.decision == "accepted" for s in steps),
            "overridden": sum(s.decision == "overridden" for s in steps),
            "timed_out": sum(s.decision == "timed_out" for s in steps),
            "final": steps[-1].state_after if steps else None,
        }
        return templates.TemplateResponse(request, "review.html", ctx)

    return r
