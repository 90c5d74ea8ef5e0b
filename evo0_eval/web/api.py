"""REST API v1 for scripts and robot runtimes (ROS, custom loops); documented by its OpenAPI
schema at /api/v1/openapi.json. Errors are one line: {"detail": "..."}."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field, StrictBool, StrictInt

from evo0_eval.scoring import ScoreError
from evo0_eval.web import model
from evo0_eval.web.service import ConsoleService, KeyReused


class OutcomeIn(BaseModel):
    score: StrictBool | StrictInt | list[StrictBool] | str = Field(
        description="true|false (binary), an integer 0..max (rings), or one boolean per "
        "stage in protocol order (stages)"
    )
    tags: list[str] = Field(default_factory=list, description="failure tags from the taxonomy")
    notes: str = ""
    duration_s: float | None = Field(None, description="rollout duration; default: since start")
    key: str | None = Field(
        None,
        max_length=model.KEY_MAX,
        description="submission key: the same key again stores nothing "
        "new and returns the stored outcome",
    )


class InvalidIn(BaseModel):
    reason: str = Field(min_length=1, max_length=500)


class StopIn(BaseModel):
    reason: str = Field("", max_length=500, description="why (default: the console's words)")


def _err(status: int, message: str) -> JSONResponse:
    return JSONResponse({"detail": message}, status_code=status)


def _json_only(request: Request) -> JSONResponse | None:
    """Every API POST must be JSON (send `{}` when there is nothing to say): a cross-site
    page cannot send that type without a CORS preflight, which this server never grants."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype != "application/json":
        return _err(415, "send the body as application/json")
    return None


def router(service: ConsoleService) -> APIRouter:
    api = APIRouter(prefix="/api/v1", tags=["console"])

    @api.get("/status", summary="The same JSON as `evo0-eval status --format json`")
    def status() -> dict[str, Any]:
        return service.status()

    @api.get(
        "/next",
        summary="The trial to run now (no policy); 204 when nothing is pending",
        responses={204: {"description": "nothing pending: the campaign is complete"}},
    )
    def next_trial() -> Any:
        view = service.next_view()
        return Response(status_code=204) if view is None else view

    @api.post(
        "/trials/{trial}/start",
        summary="Mark the rollout of the trial to run now as started (409 for any other trial)",
    )
    def start(trial: int, request: Request) -> Any:
        if (bad := _json_only(request)) is not None:
            return bad
        service.start(trial)
        return {"trial": trial, "started": True}

    @api.post(
        "/trials/{trial}/outcome",
        response_model=None,  # no response validation: a second hop to the thread pool
        summary="Score the trial to run now (idempotent by "
        "key); `next` is what GET /next now answers",
        responses={
            422: {
                "description": "bad score or tag, or a key sent again with "
                "another body; nothing stored"
            },
            409: {
                "description": "trial not pending, not the trial to run now, "
                "or its keyed outcome was undone; nothing "
                "stored"
            },
        },
    )
    def outcome(trial: int, body: OutcomeIn, request: Request) -> Any:
        if (bad := _json_only(request)) is not None:
            return bad
        spec = service.spec_for(trial)
        try:
            fields = model.parse_api_score(spec, body.score)
            tags = model.parse_tag_list(list(service.protocol.failure_tags), body.tags)
            notes = model.parse_notes(body.notes)
            duration = model.parse_duration(body.duration_s)
        except ScoreError as exc:
            return _err(422, str(exc))
        fields = model.Outcome(
            success=fields.success, score=fields.score, stages=fields.stages, tags=tags, notes=notes
        )
        try:
            saved = service.record(trial, fields, body.key, duration, with_next=True)
        except (KeyReused, ScoreError) as exc:
            return _err(422, str(exc))
        # The next trial rides along: a runtime's step is one round trip, not POST then GET
        # (read in the save's session; a replay or a station reads it now).
        nxt = saved.next if saved.next_read else service.next_view()
        return {**saved.outcome, "next": nxt}

    @api.post(
        "/trials/{trial}/invalid",
        summary="Mark the trial to run now invalid; a replacement runs at the end of its cell",
    )
    def invalid(trial: int, body: InvalidIn, request: Request) -> Any:
        if (bad := _json_only(request)) is not None:
            return bad
        try:
            return service.invalidate(trial, body.reason)
        except ScoreError as exc:  # no reason, or one that cannot be stored
            return _err(422, str(exc))

    @api.post(
        "/estop",
        summary="Stop the robot now: the router forwards no action, the running trial is "
        "marked invalid; the next trial needs POST /estop/resume",
    )
    def estop(body: StopIn, request: Request) -> Any:
        if (bad := _json_only(request)) is not None:
            return bad
        try:
            return service.estop(body.reason, source="api")
        except ScoreError as exc:
            return _err(422, str(exc))

    @api.post("/estop/resume", summary="Lift the robot's stop: the next trial may start")
    def estop_resume(request: Request) -> Any:
        if (bad := _json_only(request)) is not None:
            return bad
        return service.resume_robot()

    @api.get("/estop", summary="The robot's stop in force ({stopped: false} when none)")
    def estop_status() -> Any:
        held = service.stopped()
        return {"stopped": False} if held is None else {"stopped": True, **held}

    @api.post("/undo", summary="Send the last scored trial back to pending")
    def undo(request: Request) -> Any:
        if (bad := _json_only(request)) is not None:
            return bad
        return service.undo()

    return api
