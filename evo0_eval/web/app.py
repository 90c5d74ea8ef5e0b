"""The FastAPI application: pages, REST API, static files (vendored htmx, our CSS and JS;
nothing is fetched from elsewhere), and the error handlers that keep every error one line."""

from __future__ import annotations

from pathlib import Path

from fastapi import Depends, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles

from evo0_eval import __version__
from evo0_eval.errors import UserError
from evo0_eval.web import api, limits, pages, review, security
from evo0_eval.web.service import ConsoleService, NotFound

STATIC = Path(__file__).with_name("static")


def create_app(
    service: ConsoleService, *, token: str | None = None, allowed_hosts: list[str] | None = None
) -> FastAPI:
    """The console for `service`'s campaign; with `token`, every request must carry it; with
    `allowed_hosts`, a request naming another Host is refused (a loopback console is not
    reachable from a web page through DNS rebinding)."""
    app = FastAPI(
        title="evo0-eval console",
        version=__version__,
        openapi_url="/api/v1/openapi.json",
        docs_url=None,
        redoc_url=None,
        description="Score a campaign's trials from a script or a robot runtime. "
        "Blinded: no response names a policy.",
        dependencies=[Depends(_ids_in_range)],
    )
    guard = security.Guard(token)
    app.state.service = service
    app.state.guard = guard
    app.mount("/static", StaticFiles(directory=str(STATIC)), name="static")
    app.include_router(api.router(service))
    app.include_router(pages.router(service, guard))
    app.include_router(review.router(service.service.store, service.campaign_id, guard))
    _handlers(app)
    app.add_middleware(limits.RequestLimits)  # inside the guard: no body is read before the token
    security.install(app, guard)
    if allowed_hosts is not None:
        from starlette.middleware.trustedhost import TrustedHostMiddleware

        app.add_middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts)
    return app


_ID_MAX = 2**63 - 1  # a database integer (SQLite and PostgreSQL BIGINT)


async def _ids_in_range(request: Request) -> None:
    """A trial id (path or query) past the database's integer range is a client's mistake
    (422), not an OverflowError from the driver (500): checked once for every route. Async
    because it only reads the request: a sync dependency costs every request a hop to the
    thread pool and back (benches/bench_console.py times the step it is part of)."""
    for where, params in (("path", request.path_params), ("query", request.query_params)):
        for name, value in params.items():
            digits = str(value).strip().lstrip("+-").lstrip("0")
            if (
                digits.isascii()
                and digits.isdigit()
                and (len(digits) > 19 or int(digits) > _ID_MAX)
            ):
                raise RequestValidationError(
                    [{"loc": (where, name), "msg": "is out of range", "type": "value_error"}]
                )


def _handlers(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        err = exc.errors()[0] if exc.errors() else {"loc": (), "msg": "invalid request"}
        where = ".".join(str(p) for p in err.get("loc", ())[1:]) or "body"
        return JSONResponse({"detail": f"{where}: {err.get('msg', 'invalid')}"}, status_code=422)

    @app.exception_handler(UserError)
    async def _user(request: Request, exc: UserError):
        status = 404 if isinstance(exc, NotFound) else 409
        if request.url.path.startswith("/api/"):
            return JSONResponse({"detail": str(exc).splitlines()[0]}, status_code=status)
        from html import escape

        return HTMLResponse(
            f"<!doctype html><title>{status}</title><p>{escape(str(exc))}</p>"
            f'<p><a href="/">Back to the console</a></p>',
            status_code=status,
        )
