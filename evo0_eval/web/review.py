"""The console's blind review (`/review`, `/api/v1/review/...`): the same review as
`evo0-eval review`, thin over `service.review` (the order, the fresh codes, what is shown,
the refusal of a second review are all the service's). A page shows one trial of the
rater's order, never its policy, trial id, display code or first score, with the score
kind's own inputs (templates/score/<kind>.html, as the trial page uses)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse
from fastapi.templating import Jinja2Templates
from pydantic import BaseModel, Field, StrictBool, StrictInt
from starlette.concurrency import run_in_threadpool

from evo0_eval.backends.cell_text import instruction_text, setup_text
from evo0_eval.errors import UserError
from evo0_eval.scoring import ScoreError
from evo0_eval.service.review import ReviewItem, ReviewService
from evo0_eval.web import model
from evo0_eval.web.security import Guard

TEMPLATES = Jinja2Templates(directory=str(Path(__file__).with_name("templates")))


class ReviewIn(BaseModel):
    rater: str = Field(min_length=1, max_length=64)
    score: StrictBool | StrictInt | list[StrictBool] | str = Field(
        description="as POST /api/v1/trials/{trial}/outcome takes it, by the cell's score kind"
    )
    notes: str = ""


def item_json(item: ReviewItem) -> dict[str, Any]:
    """A review item as the API and the page show it: no policy, trial id or first score."""
    cell = item.cell
    level = None
    if cell.condition is not None and cell.level is not None and cell.level.id != cell.condition.id:
        level = cell.level.title
    return {
        "code": item.code,
        "position": item.position,
        "total": item.total,
        "reviewed": item.reviewed,
        "task_title": cell.task.title,
        "condition_title": cell.condition.title if cell.condition is not None else None,
        "level_title": level,
        "instruction": instruction_text(cell),
        "setup": setup_text(cell, item.initial),
        "initial": item.initial,
        "video": item.video,
        "score": model.score_spec(cell.score),
    }


def router(store, campaign_id: int, guard: Guard) -> APIRouter:
    """The review pages and API of the console's campaign."""
    pages = APIRouter()

    def opened(rater: str | None) -> ReviewService:
        svc = ReviewService(store, campaign_id, rater, face="console")
        svc.open()
        return svc

    def next_json(rater: str | None) -> dict[str, Any]:
        svc = opened(rater)
        item = svc.next()
        if item is None:
            return {"done": True, "rater": svc.rater}
        return {"done": False, "rater": svc.rater, **item_json(item)}

    @pages.get("/api/v1/review/next", tags=["review"], summary="The rater's next trial to review")
    def api_next(rater: str = "") -> Any:
        return next_json(rater)

    @pages.post("/api/v1/review/{code}", tags=["review"], summary="Store the rater's score")
    def api_review(code: str, body: ReviewIn, request: Request) -> Any:
        ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if ctype != "application/json":  # as every API POST: no cross-site simple request
            return JSONResponse({"detail": "send the body as application/json"}, status_code=415)
        svc = ReviewService(store, campaign_id, body.rater, face="console")
        item = svc.item(code)
        try:
            outcome = model.parse_api_score(item.cell.score, body.score)
            notes = model.parse_notes(body.notes)
        except ScoreError as exc:
            return JSONResponse({"detail": f"score: {exc}"}, status_code=422)
        saved = svc.record(code, outcome, notes)
        return {"code": saved.code, "reviewed": saved.reviewed, "total": saved.total}

    @pages.get("/review/{code}/video", include_in_schema=False)
    def video(code: str, rater: str = ""):
        """The trial's stored video under its fresh code: the rater watches it without
        seeing its path (which may name the policy or the run's display code)."""
        from fastapi.responses import FileResponse

        path = ReviewService(store, campaign_id, rater, face="console").video_file(code)
        if not path or not Path(path).is_file():
            return HTMLResponse("<!doctype html><p>No video stored for this trial.</p>", 404)
        return FileResponse(path, filename=f"{code}{Path(path).suffix}")

    def render(request: Request, status: int = 200, **ctx) -> HTMLResponse:
        ctx.update(request=request, csrf=request.state.csrf, campaign=campaign_id)
        ctx.setdefault("name", f"campaign {campaign_id}")
        return TEMPLATES.TemplateResponse(request, "review.html", ctx, status_code=status)

    @pages.get("/review", response_class=HTMLResponse, include_in_schema=False)
    def page(request: Request, rater: str = "", saved: str = "") -> HTMLResponse:
        if not rater.strip():
            return render(request, ask_rater=True)
        try:
            data = next_json(rater)
        except UserError as exc:
            return render(request, 409, ask_rater=True, error=str(exc))
        return render(request, r=data, rater=data["rater"], saved=saved, values={})

    @pages.post("/review/{code}", include_in_schema=False)
    async def post(code: str, request: Request):
        form = await request.form()
        if not guard.csrf_ok(request.cookies.get("evo0_sid"), form.get("csrf")):
            await form.close()
            return HTMLResponse("<!doctype html><p>CSRF check failed.</p>", status_code=403)
        return await run_in_threadpool(score_by_form, request, code, form)

    def score_by_form(request: Request, code: str, form):
        rater = str(form.get("rater") or "")
        svc = ReviewService(store, campaign_id, rater, face="console")
        item = svc.item(code)
        try:
            outcome = model.parse_form_score(item.cell.score, form)
            notes = model.parse_notes(str(form.get("notes") or ""))
            svc.record(code, outcome, notes)
        except ScoreError as exc:
            data = {"done": False, "rater": svc.rater, **item_json(item)}
            values = {k: form.get(k) for k in form}
            return render(request, 422, r=data, rater=svc.rater, error=str(exc), values=values)
        from urllib.parse import urlencode

        query = urlencode({"rater": svc.rater, "saved": code})
        return RedirectResponse(f"/review?{query}", status_code=303)

    return pages
