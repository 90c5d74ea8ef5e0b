"""The operator's pages: the trial page (what the CLI shows, score inputs by kind, timer,
invalid, undo, a "saved" echo), the completion page and the live dashboard. Every form
carries the session's CSRF token; every write redirects (303) so a reload re-sends nothing."""

from __future__ import annotations

import secrets
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, RedirectResponse
from fastapi.templating import Jinja2Templates
from starlette.concurrency import run_in_threadpool

from evo0_eval.scoring import ScoreError
from evo0_eval.web import model
from evo0_eval.web.security import Guard
from evo0_eval.web.service import Conflict, ConsoleService

TEMPLATES = Jinja2Templates(directory=str(Path(__file__).with_name("templates")))
NOTES = {"nothing_to_undo": "Nothing to undo yet."}


def _home(**query) -> RedirectResponse:
    q = "&".join(f"{k}={v}" for k, v in query.items())
    return RedirectResponse("/" + (f"?{q}" if q else ""), status_code=303)


def router(service: ConsoleService, guard: Guard) -> APIRouter:
    pages = APIRouter(include_in_schema=False)

    def render(request: Request, name: str, status: int = 200, **ctx) -> HTMLResponse:
        ctx.update(
            request=request,
            csrf=request.state.csrf,
            campaign=service.campaign_id,
            name=service.name,
            blinded=service.blinded,
            stopped=service.stopped(),  # the banner and Resume robot (base.html)
        )
        return TEMPLATES.TemplateResponse(request, name, ctx, status_code=status)

    def trial_page(
        request: Request,
        status: int = 200,
        *,
        error: str | None = None,
        values: dict | None = None,
        flash: dict | None = None,
    ) -> HTMLResponse:
        view = service.next_view(page=True)
        if view is None:
            return render(
                request, "done.html", status, data=service.status(), flash=flash, error=error
            )
        return render(
            request,
            "trial.html",
            status,
            t=view,
            flash=flash,
            error=error,
            values=values if values is not None else view["prefill"],
            key=secrets.token_urlsafe(16),
        )

    async def checked_form(request: Request):
        """The posted form when its CSRF value is right, else None. The console's forms carry
        text only, so a form with a file in it is refused too, and a refused form is closed
        here: its uploads are spooled temporary files nobody else would close."""
        form = await request.form()
        texts = all(isinstance(v, str) for v in form.values())
        if not texts or not guard.csrf_ok(request.cookies.get("evo0_sid"), form.get("csrf")):
            await form.close()
            return None
        return form

    def forbidden(request: Request) -> HTMLResponse:
        return HTMLResponse(
            "<!doctype html><title>403</title><p>This form has expired or "
            'came from another page (CSRF check failed). <a href="/">Reload '
            "the console</a> and try again.</p>",
            status_code=403,
        )

    @pages.get("/", response_class=HTMLResponse)
    def index(
        request: Request,
        saved: int | None = None,
        undone: int | None = None,
        invalid: int | None = None,
        note: str | None = None,
    ) -> HTMLResponse:
        flash = None
        if saved is not None:
            flash = {"kind": "saved", "outcome": service.stored(saved)}
        elif undone is not None:
            flash = {"kind": "undone", "trial": service.trial_brief(undone)}
        elif invalid is not None:
            flash = {"kind": "invalid", "trial": service.trial_brief(invalid)}
        elif note in NOTES:
            flash = {"kind": "note", "text": NOTES[note]}
        return trial_page(request, flash=flash)

    @pages.post("/trials/{trial}/start")
    async def start(trial: int, request: Request):
        if await checked_form(request) is None:
            return forbidden(request)
        await run_in_threadpool(service.start, trial)
        return _home()

    @pages.post("/trials/{trial}/outcome")
    async def outcome(trial: int, request: Request):
        form = await checked_form(request)
        if form is None:
            return forbidden(request)
        return await run_in_threadpool(score_by_form, request, trial, form)

    def score_by_form(request: Request, trial: int, form):
        """Parse and store in one worker-thread hop; a bad answer re-renders the page with
        the answers kept (422), a trial scored meanwhile shows the current one (409)."""
        try:
            spec = service.spec_for(trial)
            fields = model.parse_form_score(spec, form)
            tags = model.parse_tag_list(list(service.protocol.failure_tags), form.getlist("tags"))
            notes = model.parse_notes(str(form.get("notes") or ""))
            duration = model.parse_duration(form.get("duration_s"))
        except ScoreError as exc:
            values = {k: form.get(k) for k in form} | {"tags": form.getlist("tags")}
            return trial_page(request, 422, error=str(exc), values=values)
        fields = model.Outcome(
            success=fields.success, score=fields.score, stages=fields.stages, tags=tags, notes=notes
        )
        try:
            service.record(trial, fields, str(form.get("key") or "") or None, duration)
        except ScoreError as exc:  # tags with a full success: the answers are kept
            values = {k: form.get(k) for k in form} | {"tags": form.getlist("tags")}
            return trial_page(request, 422, error=str(exc), values=values)
        except Conflict as exc:
            return trial_page(request, 409, error=str(exc))
        return _home(saved=trial)

    @pages.post("/trials/{trial}/invalid")
    async def invalid(trial: int, request: Request):
        form = await checked_form(request)
        if form is None:
            return forbidden(request)
        try:
            await run_in_threadpool(service.invalidate, trial, str(form.get("reason") or ""))
        except (ScoreError, Conflict) as exc:
            error = str(exc)  # the lambda runs in a thread, after `except` has unbound exc
            return await run_in_threadpool(lambda: trial_page(request, 422, error=error))
        return _home(invalid=trial)

    @pages.post("/estop")
    async def estop(request: Request):
        """The Stop robot button (every page): the router holds from its next call."""
        form = await checked_form(request)
        if form is None:
            return forbidden(request)
        try:
            await run_in_threadpool(service.estop, str(form.get("reason") or ""))
        except ScoreError as exc:
            error = str(exc)
            return await run_in_threadpool(lambda: trial_page(request, 422, error=error))
        return _home()

    @pages.post("/estop/resume")
    async def estop_resume(request: Request):
        if await checked_form(request) is None:
            return forbidden(request)
        await run_in_threadpool(service.resume_robot)
        return _home()

    @pages.post("/undo")
    async def undo(request: Request):
        if await checked_form(request) is None:
            return forbidden(request)
        try:
            undone = await run_in_threadpool(service.undo)
        except Conflict:
            return _home(note="nothing_to_undo")
        return _home(undone=undone["trial"])

    @pages.get("/dashboard", response_class=HTMLResponse)
    def dashboard(request: Request) -> HTMLResponse:
        return render(request, "dashboard.html", data=_dash(service.status()))

    @pages.get("/dashboard/cells", response_class=HTMLResponse)
    def dashboard_cells(request: Request) -> HTMLResponse:
        return render(request, "_cells.html", data=_dash(service.status()))

    return pages


def _dash(data: dict) -> dict:
    """Status JSON plus per-cell scored fraction; a cell's `decision` (sequential stopping)
    is shown when the status JSON carries one."""
    for c in data["cells"]:
        valid = c["done"] + c["pending"]
        c["pct"] = round(100 * c["done"] / valid) if valid else 100
    data["decisions"] = any(c.get("decision") for c in data["cells"])
    valid = data["done"] + data["pending"]
    data["pct"] = round(100 * data["done"] / valid) if valid else 100
    return data
